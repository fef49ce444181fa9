"""Per-episode objectives of goal-task episodes: what a switch-distance search can optimise.

Every objective is a number per episode, computed from running sums that
`EpisodeTotals.add` takes from each `tasks.runner.Step` of a `GoalTask`, so one
rollout yields all of them and every consumer (CMA-ES candidate fitness, the
threshold sweep, `eval multiskill --json`) means the same thing by a name.

  r_g                the normalised goal-tracking term summed over the episode
                     (r_vg / speed_cap^2, the sum / 16: each step in [0, 1])
  r_g_raw            the paper's raw r_g summed (up to 8 + 4 cap^2 + 4 a step)
  r                  the training reward summed, with the episode's own contact
                     pattern: a candidate is paid for agreeing with itself
  fall_cost          falls in the episode (`tasks.falls.FallCounter`)
  energy             mechanical joint work, sum_t sum_j |tau_j qdot_j| dt, J
  cost_of_transport  energy / (m g path length), the path floored at 1 m
  r_g_energy         r_g - energy / (m g * 1 m): reaching the goal at a price on
                     energy, one unit of r_g (a step at the goal, upright) per
                     the work of lifting the robot by 1 m
  r_task             the training reward without its contact-pattern term,
                     sum (weight_goal r_g + weight_rest r_e - fall_penalty fell):
                     the task's own price on torque, joint speed, posture and
                     falls, and nothing a candidate's thresholds define
  time_to_goal       seconds until the trunk is first within GOAL_REACHED_M of
                     the goal; the episode's length where it never is: what a
                     switch should buy, and what r_g barely sees (its position
                     kernel pays a robot close to the goal almost as much as
                     one on it, its height and attitude factors pay a steady
                     bound over a fast gallop)
  time_energy        time_to_goal + TIME_PER_WORK_S x energy / (m g * 1 m): the
                     trip's time with its work priced in seconds, the biology's
                     least energy per distance traded against getting there
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skillswitch import rewards
from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import GRAVITY
from skillswitch.tasks.goal import GOAL_REACHED_M, pattern_free_reward
from skillswitch.tasks.skills import DT

COT_MIN_PATH_M = 1.0   # cost of transport divides by at least this path (a robot that stays put)
# time_energy's price of work: 0.1 s per m g x 1 m of joint work (1 s is worth lifting the robot by
# 10 m), the ratio of the two terms' spreads over a composite's threshold landscape (1.3 s of time
# against 12 m g x 1 m of work); every price from 0.05 to 0.3 s has the same best cell there
# (docs/design.md, "Switch discovery")
TIME_PER_WORK_S = 0.1


@dataclass(frozen=True)
class Objective:
    name: str
    higher_is_better: bool
    unit: str
    help: str


OBJECTIVES = {o.name: o for o in (
    Objective("r_g", True, "", "the normalised goal-tracking term r_g summed over the episode"),
    Objective("r_g_raw", True, "", "the paper's raw r_g summed over the episode"),
    Objective("r", True, "", "the training reward r summed over the episode, with the episode's own contact pattern"),
    Objective("fall_cost", False, "falls", "falls in the episode"),
    Objective("energy", False, "J", "mechanical joint work over the episode, sum |tau qdot| dt"),
    Objective("cost_of_transport", False, "", "mechanical work / (m g path length), path floored at 1 m"),
    Objective("r_g_energy", True, "", "r_g summed minus the mechanical work in units of m g x 1 m"),
    Objective("r_task", True, "", "the training reward summed without its contact-pattern term (goal, r_e, falls)"),
    Objective("time_to_goal", False, "s", f"seconds until the goal is first reached (within {GOAL_REACHED_M:g} m); "
                                         "the episode's length if never"),
    Objective("time_energy", False, "s", f"time_to_goal plus {TIME_PER_WORK_S:g} s per m g x 1 m of mechanical work"),
)}


def objective(name: str) -> Objective:
    """The objective called `name`; an unknown name is a one-line error naming the valid ones."""
    if name not in OBJECTIVES:
        raise SkillswitchError(f"unknown objective {name!r}; valid: {', '.join(OBJECTIVES)}")
    return OBJECTIVES[name]


class EpisodeTotals:
    """Running per-robot sums over the steps of one batch of goal-task episodes (`add` each
    `tasks.runner.Step`); `values()` gives every objective per robot."""

    def __init__(self, task):
        n = task.num
        self.task = task
        self.mass = float(task.sim.models[0].body_mass.sum())
        self.r_g, self.r_g_raw, self.r, self.r_task = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        self.falls, self.work, self.path = np.zeros(n), np.zeros(n), np.zeros(n)
        self._xy = task.sim.state.base_pos[:, :2].copy()
        self.steps, self.reached_after = 0, np.full(n, np.nan)   # steps until first within GOAL_REACHED_M

    def add(self, step) -> None:
        s, c = step.state, self.task.config
        self.r_g += rewards.goal_tracking(s, self.task.goal_xy, c.base_height_target, c.speed_cap, normalized=True)
        self.r_g_raw += rewards.goal_tracking(s, self.task.goal_xy, c.base_height_target, c.speed_cap)
        self.r += step.reward
        self.r_task += pattern_free_reward(step.info["components"], c)
        self.falls += step.info["components"]["fell"]
        self.work += np.abs(s.joint_torque * s.joint_vel).sum(axis=1) * DT
        xy = s.base_pos[:, :2]
        self.path += np.linalg.norm(xy - self._xy, axis=1)
        self._xy = xy.copy()
        self.steps += 1
        first = (step.info["distance"] < GOAL_REACHED_M) & np.isnan(self.reached_after)
        self.reached_after[first] = self.steps

    def values(self) -> dict[str, np.ndarray]:
        """Every objective of OBJECTIVES, (N,) per episode."""
        weight = self.mass * GRAVITY
        time_to_goal = np.where(np.isnan(self.reached_after), self.steps, self.reached_after) * DT
        return {"r_g": self.r_g.copy(), "r_g_raw": self.r_g_raw.copy(), "r": self.r.copy(),
                "fall_cost": self.falls.copy(), "energy": self.work.copy(),
                "cost_of_transport": self.work / (weight * np.maximum(self.path, COT_MIN_PATH_M)),
                "r_g_energy": self.r_g - self.work / weight, "r_task": self.r_task.copy(),
                "time_to_goal": time_to_goal, "time_energy": time_to_goal + TIME_PER_WORK_S * self.work / weight}
