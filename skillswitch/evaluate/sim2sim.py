"""Sim-to-sim: a shipped policy evaluated with its task's simulator swapped for another one.

The task, its seeds, observation, reward and metrics stay ours (`evaluate.rollout.evaluate`
for an expert, `evaluate.multiskill.evaluate_multiskill` for the composite); only `task.sim`
changes, through the evaluations' `wrap` hook, before the first reset.  "mujoco" is the
baseline (our own eval, the same numbers as `skillswitch eval`), "pybullet" the second
simulator with its own A1 model (`sim.pybullet_a1`).  docs/sim2sim.md has the results.
"""
from __future__ import annotations

import os
from pathlib import Path

from skillswitch.errors import SkillswitchError

SIMULATORS = ("mujoco", "pybullet")


def _simulator_swap(simulator: str, opened: list):
    """The evaluations' `wrap`: None keeps MuJoCo; else each task's sim is replaced by a
    PyBulletA1Batch on the task's floor, appended to `opened` to be closed after the run."""
    if simulator not in SIMULATORS:
        raise SkillswitchError(f"unknown simulator {simulator!r}; valid: {', '.join(SIMULATORS)}")
    if simulator == "mujoco":
        return None
    from skillswitch.sim.pybullet_a1 import PyBulletA1Batch

    def swap(task):
        task.sim = PyBulletA1Batch(task.num, friction=task.config.friction)
        opened.append(task.sim)
        return task

    return swap


def sim2sim(policy_dir: str | os.PathLike, simulator: str = "pybullet", episodes: int = 10, seed: int = 5000) -> dict:
    """Evaluate the shipped policy in `policy_dir` (an expert's folder, or a composite's, one
    holding multiskill.json) on `simulator` (SIMULATORS), `episodes` deterministic episodes
    (goals for the composite) from `seed`.

    Returns our eval's metrics (JSON-ready) plus "policy", "simulator" and "kind" ("expert" or
    "multiskill"): for an expert `evaluate`'s dict (fall_rate, contact_match,
    mean_forward_speed, gait, ...), for the composite `evaluate_multiskill`'s (goal_reach_rate,
    goal_reach_rate_front, fall_rate, falls, ...)."""
    if episodes < 1:
        raise SkillswitchError(f"episodes must be >= 1, got {episodes}")
    opened: list = []
    swap = _simulator_swap(simulator, opened)
    folder = Path(policy_dir)
    try:
        if (folder / "multiskill.json").is_file():
            from skillswitch.evaluate.multiskill import evaluate_multiskill
            from skillswitch.policies.multiskill import load_multiskill

            kind = "multiskill"
            result = evaluate_multiskill(load_multiskill(folder), episodes=episodes, seed=seed, wrap=swap)
        else:
            from skillswitch.evaluate.rollout import evaluate, evaluation_config
            from skillswitch.policies.saved import load_policy

            kind = "expert"
            policy = load_policy(folder)
            config = evaluation_config(policy, policy.skill)
            result = evaluate(config, policy.act, episodes=episodes, seed=seed, wrap=swap)
    finally:
        for sim in opened:
            sim.close()
    return {"policy": str(policy_dir), "simulator": simulator, "kind": kind, **result}
