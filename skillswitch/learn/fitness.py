"""CMA-ES candidate fitness: a callable `fitness(candidate: Candidate) -> float`, lower is better.

A fitness is an object that holds what every candidate of a generation shares
(the learner's state, replay batches, the goal task's config); the search sends
it to the workers once per generation and calls it with each typed `Candidate`
(its thresholds, seed and budget), so a value depends on nothing but the two.

Both RL fitnesses score E evaluation episodes of a policy at the candidate's
thresholds by an objective of `tasks.objectives` (the cost is minus its
per-episode mean, or the mean for an objective where lower is better):
  `RolloutFitness`        for a gating network that observes its thresholds: the
                          current policy, told the candidate's, on E episodes
                          every candidate shares (common random numbers); no
                          training, so the fitness differences are the
                          thresholds' alone;
  `BranchAndTrainFitness` for a gating network blind to them (the paper's
                          setting; docs/design.md): branch the learner, train K
                          SAC updates on replay batches relabelled for the
                          candidate's thresholds, then score the branch.
`SyntheticBowlFitness` has a known optimum, for tests and smoke runs.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.tasks.goal import COMPONENTS, GoalConfig, GoalTask, goal_bearing, goal_layout, relabel, threshold_features
from skillswitch.tasks.objectives import EpisodeTotals, objective as objective_named
from skillswitch.tasks.runner import run
from skillswitch.tasks.sensors import training_task

CANDIDATE_FITNESSES = ("branch_and_train", "rollout")


@dataclass(frozen=True)
class Candidate:
    """What the search gives one candidate (`learn.switching.SwitchSearch.evaluate`)."""
    x1: float
    x2: float
    seed: int            # the generation's under common random numbers, else the candidate's own
    generation: int      # 0-based
    index: int           # within the generation
    updates: int         # K: SAC updates of a branch
    eval_episodes: int   # E: evaluation episodes

    @property
    def thresholds(self) -> tuple[float, float]:
        return self.x1, self.x2


Fitness = Callable[[Candidate], float]


def _deterministic_act(policy) -> Callable[[np.ndarray], np.ndarray]:
    """The mean action of a SACState's actor, or of the saved composite in folder `policy`."""
    if isinstance(policy, (str, os.PathLike)):
        from skillswitch.policies.multiskill import load_multiskill

        return load_multiskill(policy).act
    from skillswitch.learn import sac

    return lambda obs: np.asarray(sac.act(policy, obs, None, deterministic=True))


def goal_objectives(policy, episodes: int, seed: int, goal: GoalConfig,
                    thresholds: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """Every objective (`tasks.objectives`) per episode of `episodes` deterministic episodes of
    `policy` (a SACState, or a saved composite's folder) in the goal task, switching at
    `thresholds` (default goal's): a gating network that observes them follows them, and r's
    contact term asks for their patterns."""
    act = _deterministic_act(policy)
    if thresholds is not None:
        goal = dataclasses.replace(goal, x1=float(thresholds[0]), x2=float(thresholds[1]))
    task = training_task(GoalTask(goal, num=episodes, seed=seed))   # observed as the composite trains
    obs = task.reset()
    totals = EpisodeTotals(task)
    run(task, lambda o, t: act(o), goal.episode_steps, obs=obs, on_step=totals.add)
    return totals.values()


def score(values: dict[str, np.ndarray], objective: str) -> float:
    """The per-episode mean of `objective`, signed so that higher is better."""
    mean = float(np.mean(values[objective]))
    return mean if objective_named(objective).higher_is_better else -mean


@dataclass(frozen=True)
class RolloutFitness:
    """-score of the policy told the candidate's thresholds, on E episodes of the goal task seeded by
    the candidate's seed (the generation's, under common random numbers)."""
    policy: Any            # the SACState whose actor is the composite (never modified), or a saved composite's folder
    goal: GoalConfig       # the evaluation task (in training, the training task: its goals, starts and pushes)
    objective: str = "r_g"

    def __post_init__(self):
        objective_named(self.objective)
        if not self.goal.observe_thresholds:
            raise SkillswitchError("the rollout fitness needs a gating network that observes its switch distances "
                                   "(goal.observe_thresholds): a blind one would score every candidate alike")

    def __call__(self, candidate: Candidate) -> float:
        values = goal_objectives(self.policy, candidate.eval_episodes, candidate.seed, self.goal, candidate.thresholds)
        return -score(values, self.objective)


@dataclass(frozen=True)
class BranchAndTrainFitness:
    """What K SAC updates with the candidate's reward make of the learner (docs/design.md).

    The branch is a copy of `state` with its PRNG key folded with the candidate's seed; it
    trains on `batches` (K pre-drawn `ReplayBuffer.sample` batches shared by the generation:
    common random numbers) relabelled for the candidate's thresholds, and, if the gating
    network observes its thresholds, observing the candidate's.  Returns -`evaluate`(branch, E, seed, thresholds): by default the branch's `score` on
    the objective over E episodes at the candidate's thresholds."""
    state: Any                           # the shared SACState (gating + critics + optimizers); never modified
    batches: Mapping[str, np.ndarray]    # (K, B, ...) with "reward_components" and "distance"
    component_names: tuple[str, ...]     # the columns of batches["reward_components"]
    goal: GoalConfig                     # reward settings, threshold observation, evaluation task
    objective: str = "r_g"               # tasks.objectives.OBJECTIVES
    # evaluate(state, episodes, seed, thresholds) -> score, higher is better; None: `score` on `objective`
    evaluate: Callable[..., float] | None = None

    def __post_init__(self):
        missing = [n for n in COMPONENTS if n not in self.component_names]
        if missing:
            raise SkillswitchError(f"branch-and-train fitness: reward components {missing} missing; "
                                   f"have {list(self.component_names)}")
        if "distance" not in self.batches:
            raise SkillswitchError("branch-and-train fitness: the batches need each transition's 'distance'")
        objective_named(self.objective)

    def __call__(self, candidate: Candidate) -> float:
        import jax

        from skillswitch.learn import sac
        from skillswitch.learn.replay import named_components

        if len(self.batches["reward"]) != candidate.updates:
            raise SkillswitchError(f"branch-and-train fitness: {len(self.batches['reward'])} batches for "
                                   f"K={candidate.updates} updates")
        x1, x2 = candidate.thresholds
        components = named_components(self.batches["reward_components"], self.component_names)
        bearing = goal_bearing(np.asarray(self.batches["next_obs"])) if self.goal.needs_bearing else None
        batches = {**self.batches, "reward": relabel(components, np.asarray(self.batches["distance"]), x1, x2,
                                                     self.goal, bearing).astype(np.float32)}
        if self.goal.observe_thresholds:
            observed = goal_layout(**self.goal.expert_features, observe_thresholds=True).slice("switch_distances")
            told = threshold_features((x1, x2), self.goal.goal_distance_max)
            for key in ("obs", "next_obs"):
                batches[key] = np.array(batches[key])
                batches[key][..., observed] = told
        state = sac.copy_state(self.state)
        state = state.replace(key=jax.random.fold_in(state.key, candidate.seed % 2**31))
        state, _ = sac.update_many(state, batches)
        evaluate = self.evaluate or (lambda branch, **kw: score(goal_objectives(branch, goal=self.goal, **kw),
                                                                self.objective))
        return -float(evaluate(state, episodes=candidate.eval_episodes, seed=candidate.seed, thresholds=(x1, x2)))


@dataclass(frozen=True)
class SyntheticBowlFitness:
    """A quadratic bowl with its minimum 0 at `optimum` (default the paper's (2.2, 4.3)), plus
    Gaussian noise of std `noise` drawn from the candidate's seed: a stand-in for the RL
    fitness in tests and smoke runs.  `pad` is ballast (tests of how fitness travels)."""
    optimum: tuple[float, float] = (2.2, 4.3)
    noise: float = 0.0
    pad: Any = None

    def __call__(self, candidate: Candidate) -> float:
        o1, o2 = self.optimum
        cost = (candidate.x1 - o1) ** 2 + (candidate.x2 - o2) ** 2
        if self.noise:
            cost += self.noise * float(np.random.default_rng(candidate.seed).normal())
        return cost
