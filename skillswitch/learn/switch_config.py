"""The switch search's config (the `switch` section of a multi-skill run config): what CMA-ES
searches over the switch distances (x1, x2), how each candidate is scored, where candidates run."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from skillswitch.config import boolean, build, field, integer, interval, non_negative, number_in, positive, validate
from skillswitch.errors import SkillswitchError
from skillswitch.learn.executors import EXECUTORS, executor_options
from skillswitch.learn.fitness import CANDIDATE_FITNESSES
from skillswitch.tasks.objectives import OBJECTIVES

THRESHOLD_SOURCES = ("mean", "best")
SCHEDULES = ("during_training", "after_training")


def _is_pair(x) -> bool:
    return (isinstance(x, tuple) and len(x) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x))


@dataclass(frozen=True)
class SwitchSearchConfig:
    # Paper, Sec. switch criteria: population 50, sigma 1, init (2, 5), x in [0, 15] m,
    # one CMA-ES generation every 20 RL iterations.
    population: int = field(50, "CMA-ES population size (candidates per generation)", integer(2), "integer >= 2")
    sigma0: float = field(1.0, "initial CMA-ES step size, m", positive, "> 0")
    x0: tuple[float, float] = field((2.0, 5.0), "initial (x1, x2), m", _is_pair, "two finite numbers")
    bounds: tuple[float, float] = field((0.0, 15.0), "box bounds of x1 and x2, m (the goal distance range)", _is_pair,
                                        "two finite numbers")
    # Ours: the gating network trains on every feasible pair within `bounds`, so a landscape over them
    # is one of trained thresholds, while the search may be kept to a smaller box.
    search_bounds: tuple[float, float] | None = field(
        None, "box bounds of x1 and x2 the search moves in, m, within bounds (null: bounds); training "
        "episodes still draw over bounds", lambda x: x is None or _is_pair(x), "null or two finite numbers")
    rl_iterations_per_generation: int = field(20, "RL iterations between CMA-ES generations", integer(1), "integer >= 1")
    # Ours: a gating network that observes its thresholds first learns to walk to the goal and only
    # later to read the thresholds; generations before then score every candidate alike.
    warmup_iterations: int = field(0, "RL iterations before the first generation's count starts (the first "
                                   "generation runs after warmup_iterations + rl_iterations_per_generation)",
                                   integer(0), "integer >= 0")
    # Ours: training episodes draw their thresholds from the search distribution; once CMA-ES
    # narrows it, a floor keeps the draws spread, so the gating network still has to read the
    # thresholds it is told and neighbouring candidates stay distinguishable.
    train_std_min: float = field(0.0, "smallest standard deviation, m, of each threshold training episodes draw "
                                 "(goal.observe_thresholds); 0: the search distribution as it is",
                                 non_negative, ">= 0")
    # Ours: an immature gating network may score one band everywhere best (from scratch: the trot,
    # docs/experiments.md); episodes drawn only where the search is then train it further there,
    # and the search locks in.  Episodes drawn over every feasible (x1, x2) keep the other bands trained.
    train_uniform_fraction: float = field(
        0.0, "fraction of training episodes whose thresholds are drawn uniformly over every feasible (x1, x2) "
        "(inside the bounds, x2 - x1 >= min_gap) instead of from the search distribution", number_in(0.0, 1.0),
        interval(0.0, 1.0))
    # Ours (docs/design.md, "CMA-ES fitness"): what a candidate's fitness costs.
    candidate_updates: int = field(200, "K: SAC updates of a candidate's branched learner", integer(1), "integer >= 1")
    eval_episodes: int = field(2, "E: evaluation episodes of a candidate (of its branch, branching)", integer(1), "integer >= 1")
    # Ours: with a gating network that follows its thresholds (goal.observe_thresholds), -sum r_g
    # prefers the fastest gait everywhere and leaves the bound no band (docs/experiments.md).
    fitness: str = field("r_g", "the objective a candidate's evaluation episodes score (tasks.objectives): "
                         + ", ".join(OBJECTIVES) + "; r_g is the paper's goal tracking", lambda x: x in OBJECTIVES,
                         " or ".join(OBJECTIVES))
    # Ours (docs/design.md, "CMA-ES fitness"): a gating network that observes its thresholds can be
    # scored at a candidate's without training; a blind one hears of it only through training.
    candidate_fitness: str = field(
        "branch_and_train", "how a candidate is scored: branch_and_train (K SAC updates on replay relabelled for it, "
        "then E episodes; the paper's setting) or rollout (the current policy told the candidate's thresholds on E "
        "shared episodes, no training; needs goal.observe_thresholds)", lambda x: x in CANDIDATE_FITNESSES,
        " or ".join(CANDIDATE_FITNESSES))
    # Ours: with a gating network that observes its thresholds, the policy can be trained over every
    # feasible pair first and searched afterwards, fixed: the search then converges onto one landscape
    # instead of chasing one that training moves (docs/design.md, "Switch discovery").
    schedule: str = field("during_training", "when generations run: during_training (one every "
                          "rl_iterations_per_generation RL iterations, the paper's) or after_training (on the trained "
                          "policy, fixed, until converged; needs candidate_fitness rollout and train_uniform_fraction 1)",
                          lambda x: x in SCHEDULES, " or ".join(SCHEDULES))
    generations: int = field(30, "after_training: the most generations the search runs", integer(1), "integer >= 1")
    stop_std: float = field(0.15, "after_training: the search ends once both thresholds' standard deviations are "
                            "below this, m", positive, "> 0")
    # Ours: a generation that draws its own episodes has costs no other generation's compare with,
    # and the episode noise (larger than a flat landscape's slope) keeps sigma from shrinking.
    fixed_episodes: bool = field(False, "every generation scores its candidates on the same episodes (one seed for "
                                 "the whole search): the fitness is one fixed function of (x1, x2)", boolean,
                                 "true/false")
    common_random_numbers: bool = field(
        True, "all candidates of a generation share one seed (same replay batches, SAC noise and evaluation "
        "episodes), so their fitness differences come from the thresholds, not from sampling luck",
        boolean, "true/false")
    # Ours: a band the gating network crosses faster than it hands over is led by no gait
    # (docs/experiments.md, "Switch discovery").
    min_gap: float = field(0.05, "smallest mid band x2 - x1, m: the lower bound of the searched band width", positive,
                           "> 0")
    thresholds_from: str = field("mean", "what training uses next: the repaired CMA-ES mean or the best candidate so far",
                                 lambda x: x in THRESHOLD_SOURCES, " or ".join(THRESHOLD_SOURCES))
    executor: str = field("serial", "where candidates run: " + ", ".join(EXECUTORS), lambda x: x in EXECUTORS,
                          " or ".join(EXECUTORS))
    workers: int = field(2, "process: worker processes; ray: CPUs of a locally started Ray", integer(1), "integer >= 1")
    ray_address: str = field("", "ray: address of a running cluster ('' starts a local Ray)",
                             lambda x: isinstance(x, str), "a string")
    seed: int = field(0, "seed of the CMA-ES sampling and of every candidate", integer(0), "integer >= 0")

    def __post_init__(self):
        validate(self)
        lo, hi = self.bounds
        if not lo < hi:
            raise SkillswitchError(f"SwitchSearchConfig.bounds = {self.bounds!r} needs lower < upper")
        if not self.min_gap < hi - lo:
            raise SkillswitchError(f"SwitchSearchConfig.min_gap = {self.min_gap!r} must be below the bounds' width {hi - lo:g}")
        if self.search_bounds is not None:
            slo, shi = self.search_bounds
            if not (lo <= slo < shi <= hi and self.min_gap < shi - slo):
                raise SkillswitchError(f"SwitchSearchConfig.search_bounds = {list(self.search_bounds)} must lie within "
                                       f"bounds {list(self.bounds)}, lower < upper, wider than min_gap {self.min_gap:g}")
        if self.schedule == "after_training" and (self.candidate_fitness != "rollout"
                                                  or self.train_uniform_fraction != 1.0):
            raise SkillswitchError("switch.schedule after_training searches the trained policy, fixed: it needs "
                                   "candidate_fitness: rollout and train_uniform_fraction: 1.0 (training on every "
                                   "feasible pair)")
        x1, x2 = self.x0
        lo, hi = self.box
        if not (lo <= x1 < x2 <= hi and x2 - x1 >= self.min_gap):
            raise SkillswitchError(f"SwitchSearchConfig.x0 = {self.x0!r} needs {lo:g} <= x1 < x2 <= {hi:g} "
                                   f"and x2 - x1 >= min_gap {self.min_gap:g}")

    @property
    def box(self) -> tuple[float, float]:
        """The bounds the search moves in: `search_bounds`, else `bounds`."""
        return self.bounds if self.search_bounds is None else self.search_bounds

    def executor_options(self) -> dict[str, Any]:
        """`make_executor(config.executor, **config.executor_options())`."""
        return executor_options(self.executor, self.workers, self.ray_address)


def switch_search_config(**overrides) -> SwitchSearchConfig:
    """The config with `overrides` (e.g. from YAML) on the defaults; unknown keys raise."""
    return build(SwitchSearchConfig, overrides)
