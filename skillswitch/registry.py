"""`skillswitch.make` / `make_vec` and the gymnasium ids: the envs as standard tools expect them.

    env = skillswitch.make("trot")                             # the task's defaults
    env = skillswitch.make("trot", policy="policies/trot")     # the task that policy was trained in
    env = gymnasium.make("skillswitch/Goal-v0", policy="policies/multiskill")
    vec = skillswitch.make_vec("bound", num_envs=16, autoreset_mode="next_step")

With `policy`, the env is built from the saved policy's own task config
(single skills: its policy.json; the goal task: a composite's multiskill.json,
or a folder of the five experts, whose clocks and inputs set the goal task's),
so its observations are the ones the policy accepts; `overrides` then change
fields of that config (friction, pushes, ...).
"""
from __future__ import annotations

import os
from pathlib import Path

from skillswitch.errors import SkillswitchError

GOAL_TASK = "goal"
# gymnasium ids, registered when skillswitch is imported
ENV_IDS = {"recovery": "skillswitch/Recovery-v0", "trot": "skillswitch/Trot-v0", "pace": "skillswitch/Pace-v0",
           "bound": "skillswitch/Bound-v0", "gallop": "skillswitch/Gallop-v0", GOAL_TASK: "skillswitch/Goal-v0"}


def env_task_config(task: str, policy: str | os.PathLike | None = None, **overrides):
    """The TaskConfig (single skills) or GoalConfig (`"goal"`) of an env of `task`, from the
    defaults or from the saved `policy`, with `overrides`."""
    from skillswitch.tasks import goal_config, task_config

    if task not in ENV_IDS:
        raise SkillswitchError(f"unknown task {task!r}; valid tasks: {', '.join(ENV_IDS)}")
    if task != GOAL_TASK:
        if policy is None:
            return task_config(task, **overrides)
        from skillswitch.policies.saved import check_compatible, load_policy, trained_task_config

        saved = load_policy(policy)
        check_compatible(saved, task)
        return trained_task_config(saved, **overrides)
    if policy is None:
        return goal_config(**overrides)
    from skillswitch.policies.multiskill import experts_goal_config, load_experts, load_multiskill, trained_goal_config

    if (Path(policy) / "multiskill.json").is_file():
        return trained_goal_config(load_multiskill(policy), **overrides)
    return experts_goal_config(load_experts(policy), **overrides)   # a folder of the five experts



def task_core(task: str, num: int, policy, overrides: dict):
    """The batched task core of `num` robots that `make` and `make_vec` wrap (and training steps)."""
    from skillswitch.tasks import GoalTask, SkillTask

    config = env_task_config(task, policy, **overrides)
    return GoalTask(config, num=num) if task == GOAL_TASK else SkillTask(config, num=num)


def make(task: str, render_mode: str | None = None, policy: str | os.PathLike | None = None, **overrides):
    """A gymnasium.Env for `task`: a single skill (recovery, trot, pace, bound, gallop; `overrides`
    replace fields of its `skillswitch.tasks.TaskConfig`) or "goal", the multi-skill goal task
    (fields of `skillswitch.tasks.goal.GoalConfig`); `policy`: a saved policy's own task (see above).
    render_mode: None, "rgb_array" (frames from `render()`) or "human" (the MuJoCo viewer)."""
    from skillswitch.tasks.envs import TaskEnv

    return TaskEnv(task_core(task, 1, policy, overrides), render_mode=render_mode)


def make_vec(task: str, num_envs: int, autoreset_mode: str = "same_step", policy: str | os.PathLike | None = None,
             **overrides):
    """`num_envs` robots of `task` (any task `make` takes) as one gymnasium VectorEnv; autoreset_mode
    "same_step" (the default, with `infos["final_obs"]`) or "next_step" (gymnasium's wrappers' default)."""
    from skillswitch.tasks.envs import TaskVecEnv

    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise SkillswitchError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    return TaskVecEnv(task_core(task, num_envs, policy, overrides), autoreset_mode=autoreset_mode)


def register_envs() -> None:
    """Register ENV_IDS with gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for task, env_id in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="skillswitch.registry:make", vector_entry_point="skillswitch.registry:make_vec",
                     kwargs={"task": task})
