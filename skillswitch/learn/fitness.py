"""CMA-ES candidate fitness, `fitness(x1, x2, context) -> float`, lower is better.

`branch_and_train_fitness` is ours (docs/design.md): branch the learner, train K
SAC updates on replay batches relabelled for the candidate's thresholds, score E
evaluation episodes.  `synthetic_bowl_fitness` has a known optimum, for tests
and smoke runs.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from skillswitch.errors import SkillswitchError


def branch_and_train_fitness(x1: float, x2: float, context: Mapping[str, Any]) -> float:
    """Our fitness (docs/design.md): what K SAC updates with (x1, x2)'s reward make of the learner.

    context:
      state          the shared SACState (gating + critics + optimizers); never modified
      replay         a ReplayBuffer whose components include `tasks.goal.COMPONENTS` and
                     with an extra named "distance"; or instead
      batches        pre-drawn `replay.sample(...)` (K, B, ...) with "reward_components"
                     and "distance" (with common random numbers all candidates may share one
                     draw, ~8 MB instead of the buffer), and optionally "component_names"
      evaluate       callable(state, episodes=E, seed=seed, thresholds=(x1, x2)) -> sum of
                     r_g (or of r, `SwitchSearchConfig.fitness`) over E episodes of `state`'s
                     policy in the goal task switching at (x1, x2)
      threshold_obs  a slice of the observation that holds the switch distances, divided by
                     goal_distance_max (`GoalConfig.observe_thresholds`), or None: the
                     branch's batches observe the candidate's
      updates (K), eval_episodes (E), seed: from the driver
      batch_size     default state.config.batch_size
      reward         a `tasks.goal.GoalReward` (GoalConfig.reward), default the paper's

    The branch is `copy_state(state)` with its PRNG key folded with `seed`, so
    the same context gives the same fitness anywhere. Returns -(what `evaluate` sums): -sum r_g by default.
    """
    import jax

    from skillswitch.learn import sac
    from skillswitch.tasks.goal import COMPONENTS, GoalReward, goal_bearing, relabel, threshold_features

    seed = int(context["seed"])
    updates = int(context["updates"])
    rng = np.random.default_rng(seed)
    if "batches" in context:
        batches = context["batches"]
        names = tuple(context.get("component_names", COMPONENTS))
    else:
        replay = context["replay"]
        names = replay.component_names
        if "distance" not in replay.extra_names:
            raise SkillswitchError("branch_and_train_fitness: the replay buffer needs a 'distance' extra")
        batch_size = int(context.get("batch_size", context["state"].config.batch_size))
        batches = replay.sample(rng, batch_size, updates)
    missing = [n for n in COMPONENTS if n not in names]
    if missing:
        raise SkillswitchError(f"branch_and_train_fitness: reward components {missing} missing; have {list(names)}")
    if len(batches["reward"]) != updates:
        raise SkillswitchError(f"branch_and_train_fitness: {len(batches['reward'])} batches for K={updates} updates")
    components = np.asarray(batches["reward_components"])[..., [names.index(n) for n in COMPONENTS]]
    reward = context.get("reward", GoalReward())
    bearing = goal_bearing(np.asarray(batches["next_obs"])) if reward.needs_bearing else None
    batches = {**batches, "reward": relabel(components, np.asarray(batches["distance"]), x1, x2, reward,
                                            bearing).astype(np.float32)}
    if context.get("threshold_obs") is not None:
        told = threshold_features((x1, x2), context["goal_distance_max"])
        for key in ("obs", "next_obs"):
            batches[key] = np.array(batches[key])
            batches[key][..., context["threshold_obs"]] = told
    state = sac.copy_state(context["state"])
    state = state.replace(key=jax.random.fold_in(state.key, seed % 2**31))
    state, _ = sac.update_many(state, batches)
    total = context["evaluate"](state, episodes=int(context["eval_episodes"]), seed=seed, thresholds=(x1, x2))
    return -float(total)


def synthetic_bowl_fitness(x1: float, x2: float, context: Mapping[str, Any]) -> float:
    """A quadratic bowl with its minimum 0 at context["optimum"] (default the paper's (2.2, 4.3)).

    context["noise"] (default 0) adds Gaussian noise of that std, drawn from
    context["seed"]: a stand-in for the RL fitness in tests and smoke runs.
    """
    o1, o2 = context.get("optimum", (2.2, 4.3))
    cost = (x1 - o1) ** 2 + (x2 - o2) ** 2
    noise = float(context.get("noise", 0.0))
    if noise:
        cost += noise * float(np.random.default_rng(int(context["seed"])).normal())
    return cost


