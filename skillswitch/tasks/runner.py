"""The one episode runner: every loop that steps a task with a policy is `run`.

Training collection (`learn.train`), single-skill evaluation
(`evaluate.rollout`), goal evaluation and the showcase (`evaluate.multiskill`),
CMA-ES candidate episodes (`learn.fitness.goal_objectives`) and the report's
video (`evaluate.report`) differ only in how they choose actions and what
they keep of each step: `act(obs, t)` and `on_step(step)`.

Both task cores (`SkillTask`, `GoalTask`) have the same protocol: `reset(idx)`
and `observe(state)` give (N, obs_dim) observations, and `step(actions)` gives
obs, reward, terminated, truncated and a dict of per-robot info arrays.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from skillswitch.sim.physics import RobotState


@dataclass(frozen=True)
class Step:
    """One batched step, as `on_step` sees it (before an autoreset replaces finished robots)."""

    t: int                      # index of the step within this call of `run`
    obs: np.ndarray             # (N, obs_dim) the observation the action was chosen on
    action: np.ndarray          # (N, 12)
    next_obs: np.ndarray        # (N, obs_dim) after the step
    reward: np.ndarray          # (N,)
    terminated: np.ndarray      # (N,) bool
    truncated: np.ndarray       # (N,) bool
    info: dict[str, np.ndarray]  # the task's per-robot info (reward terms or components, ...)
    state: RobotState           # the robots after the step

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


Act = Callable[[np.ndarray, int], Any]


def run(task, act: Act, steps: int, obs: np.ndarray | None = None, on_step: Callable[[Step], None] | None = None,
        before_step: Callable[[Any, int], None] | None = None, autoreset: bool = False,
        stop_when_done: bool = False) -> np.ndarray:
    """Step `task` up to `steps` times with `act(obs, t) -> actions`; returns the last observation.

    obs: the current observation (default: the task's observation of its current state).
    before_step(task, t): may push robots or move goals before step t; the observation is
        then taken again, so the policy sees what it is judged on.
    autoreset: robots whose episode ended start a new one at once (their `next_obs` in
        `on_step` is still the final one).
    stop_when_done: return once every robot's episode has ended (for a single-robot episode)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return _run(task, act, steps, obs, on_step, before_step, autoreset, stop_when_done)


def _run(task, act: Act, steps: int, obs: np.ndarray | None, on_step, before_step, autoreset: bool,
         stop_when_done: bool) -> np.ndarray:
    """`run`'s loop, with one BLAS thread: a policy's products are small, and a pool of BLAS threads
    both slows them beside MuJoCo's stepping threads and changes their sums' order, so that a library
    call and the CLI (whose entry point sets one thread for the process) would give different rollouts."""
    obs = task.observe(task.sim.state) if obs is None else obs
    for t in range(steps):
        if before_step is not None:
            before_step(task, t)
            obs = task.observe(task.sim.state)
        action = act(obs, t)
        next_obs, reward, terminated, truncated, info = task.step(action)
        step = Step(t, obs, action, next_obs, reward, terminated, truncated, info, task.sim.state)
        if on_step is not None:
            on_step(step)
        done = step.done
        if stop_when_done and done.all():
            return next_obs
        if autoreset and done.any():
            next_obs = task.reset(np.flatnonzero(done))
        obs = next_obs
    return obs
