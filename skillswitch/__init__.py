"""skillswitch: agile multi-skill locomotion for a simulated Unitree A1.

    env = skillswitch.make("trot", friction=0.7)        # a gymnasium.Env
    vec = skillswitch.make_vec("bound", num_envs=16)    # a gymnasium VectorEnv
"""
from __future__ import annotations

__version__ = "0.1.0"


def make(name: str, /, render_mode: str | None = None, **overrides):
    """A gymnasium.Env for task `name`: a single skill (recovery, trot, pace,
    bound, gallop; `overrides` replace fields of its `skillswitch.tasks.TaskConfig`)
    or "goal", the multi-skill goal task (fields of `skillswitch.tasks.goal.GoalConfig`)."""
    from skillswitch.tasks import GoalEnv, SkillEnv, goal_config, task_config

    if name == "goal":
        return GoalEnv(goal_config(**overrides), render_mode=render_mode)
    return SkillEnv(task_config(name, **overrides), render_mode=render_mode)


def make_vec(name: str, /, num_envs: int, **overrides):
    """N robots of task `name` as a gymnasium VectorEnv with same-step autoreset."""
    from skillswitch.tasks import SkillVecEnv, task_config

    return SkillVecEnv(task_config(name, **overrides), num_envs)
