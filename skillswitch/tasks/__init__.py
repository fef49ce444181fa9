"""Tasks: the five single-skill tasks (and, later, the goal task)."""
from skillswitch.tasks.config import TASK_NAMES, TaskConfig, task_config
from skillswitch.tasks.envs import GoalEnv, SkillEnv, SkillVecEnv
from skillswitch.tasks.goal import GoalConfig, GoalTask, goal_config
from skillswitch.tasks.skills import SkillTask, observation_layout, observe

__all__ = ["TASK_NAMES", "GoalConfig", "GoalEnv", "GoalTask", "goal_config", "SkillEnv", "SkillTask", "SkillVecEnv", "TaskConfig", "observation_layout", "observe", "task_config"]
