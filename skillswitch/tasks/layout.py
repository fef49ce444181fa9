"""Observation layouts: named blocks in order, the one place that knows where a block lies.

A task builds its layout (`skill_layout`, `tasks.goal.goal_layout`) and writes
each block by name; policies, composites and saved-policy metadata read blocks
by name (`layout.slice("goal_xy")`, `layout.indices(names)`), so adding a block
changes the layout function and the code that fills it, nothing else.
"""
from __future__ import annotations

import operator
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np
from numba import literal_unroll, njit

from skillswitch.robot.constants import NOMINAL_POSE, NUM_JOINTS

# What every task observes first: the paper's proprioceptive state.
STATE_BLOCKS = (("gravity_base", 3), ("ang_vel_base", 3), ("lin_vel_heading", 3),
                ("joint_pos_minus_nominal", NUM_JOINTS))


@dataclass(frozen=True)
class ObservationLayout:
    blocks: tuple[tuple[str, int], ...]

    @cached_property
    def dim(self) -> int:
        return sum(size for _, size in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.blocks)

    def __contains__(self, name: str) -> bool:
        return name in self.names

    @cached_property
    def slices(self) -> dict[str, slice]:
        """Every block's slice by name (`slice(name)` for one, with a clear error)."""
        out, start = {}, 0
        for name, size in self.blocks:
            out[name] = slice(start, start + size)
            start += size
        return out

    def slice(self, name: str) -> slice:
        """Where block `name` lies in the observation (KeyError if this layout has none)."""
        if name not in self.slices:
            raise KeyError(f"observation layout {list(self.names)} has no block {name!r}")
        return self.slices[name]

    def indices(self, names: Iterable[str]) -> tuple[int, ...]:
        """The observation indices of blocks `names`, in the order given."""
        return tuple(i for name in names for i in range(self.slice(name).start, self.slice(name).stop))

    @cached_property
    def state_writers(self) -> tuple:
        """What `write_state` needs of STATE_BLOCKS, looked up once: their first columns, a getter of
        their fields from a state and their references."""
        readings = [READINGS[name] for name, _ in STATE_BLOCKS]
        return (np.array([self.slice(name).start for name, _ in STATE_BLOCKS]),
                operator.attrgetter(*(field for field, _ in readings)), tuple(reference for _, reference in readings))

    def to_list(self) -> list[list]:
        """`[[name, size], ...]`, as saved-policy metadata records it."""
        return [[name, size] for name, size in self.blocks]


def _as_is(size: int) -> np.ndarray:
    """The reference of a field read as it is: zeros, read-only like NOMINAL_POSE (one array type for numba)."""
    zeros = np.zeros(size)
    zeros.setflags(write=False)
    return zeros


# How each measured block is read from a RobotState (or anything with its fields, such as
# `tasks.sensors`' sensed readings): a field less a reference; the policies' STATE_BLOCKS and the
# estimator's blocks.
READINGS = {
    "gravity_base": ("gravity_base", _as_is(3)),
    "ang_vel_base": ("ang_vel_base", _as_is(3)),
    "lin_vel_heading": ("lin_vel_heading", _as_is(3)),
    "joint_pos_minus_nominal": ("joint_pos", NOMINAL_POSE),
    "joint_vel": ("joint_vel", _as_is(NUM_JOINTS)),
}


def read(name: str, s) -> np.ndarray:
    """The measured block `name` (N, size) of the RobotState (or readings) `s`."""
    field, reference = READINGS[name]
    return getattr(s, field) - reference


def write_state(obs, layout: ObservationLayout, s) -> None:
    """Fill `layout`'s STATE_BLOCKS of `obs` (N, dim) from the RobotState `s`, in one compiled call
    (at one robot a numpy call costs more than its floats)."""
    starts, fields, references = layout.state_writers
    _write_blocks(obs, starts, fields(s), references)


@njit(cache=True)
def _write_blocks(obs, starts, values, references):
    """obs[:, starts[k]:starts[k] + size] = values[k] - references[k] for each block k."""
    k = 0
    for value in literal_unroll(values):
        start, reference = starts[k], references[k]
        for i in range(value.shape[0]):
            for j in range(value.shape[1]):
                obs[i, start + j] = value[i, j] - reference[j]
        k += 1


# The velocity estimator (`policies.estimator`): what it estimates, and what it reads: every
# other state block now and at the ESTIMATOR_HISTORY - 1 steps before, then the joint velocities.
ESTIMATED_BLOCK = "lin_vel_heading"
ESTIMATOR_HISTORY = 3


def lagged(name: str, lag: int) -> str:
    """The estimator block of state block `name` `lag` policy steps ago."""
    return name if lag == 0 else f"{name}_prev{lag}"


# estimator block -> (the reading it holds, how many steps ago), in the estimator's input order
_ESTIMATOR_SOURCES = {**{lagged(name, lag): (name, lag) for name, _ in STATE_BLOCKS if name != ESTIMATED_BLOCK
                         for lag in range(ESTIMATOR_HISTORY)}, "joint_vel": ("joint_vel", 0)}
_SIZES = {**dict(STATE_BLOCKS), "joint_vel": NUM_JOINTS}
ESTIMATOR_BLOCKS = tuple((block, _SIZES[name]) for block, (name, _) in _ESTIMATOR_SOURCES.items())
ESTIMATOR_LAYOUT = ObservationLayout(ESTIMATOR_BLOCKS)


def write_estimator_input(x, history) -> None:
    """Fill the estimator's input `x` (N, ESTIMATOR_LAYOUT.dim) from `history`, the readings of
    now, one step ago, ... (ESTIMATOR_HISTORY of them, each with a RobotState's fields)."""
    for block, (name, lag) in _ESTIMATOR_SOURCES.items():
        x[:, ESTIMATOR_LAYOUT.slice(block)] = read(name, history[lag])


@cache   # every observation asks for its layout: build each once
def skill_layout(periodic: bool, turning: bool = False, previous_action: bool = False,
                 speed_commanded: bool = False, desired_contact: bool = False) -> ObservationLayout:
    """A single skill's observation: the state, for periodic skills the clock (sin 2 pi phi,
    cos 2 pi phi) and if asked the pattern's feet down at it, for turning experts the commanded
    yaw rate, for speed-commanded experts the commanded forward speed, and if asked the previous
    action."""
    return ObservationLayout(STATE_BLOCKS + (("phase_sin_cos", 2),) * periodic
                             + (("desired_contact", 4),) * desired_contact + (("yaw_rate_command", 1),) * turning
                             + (("speed_command", 1),) * speed_commanded
                             + (("previous_action", NUM_JOINTS),) * previous_action)
