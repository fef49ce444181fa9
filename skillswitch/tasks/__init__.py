"""Tasks: the five single-skill tasks (and, later, the goal task)."""
from skillswitch.tasks.config import TASK_NAMES, TaskConfig, task_config
from skillswitch.tasks.envs import SkillEnv, SkillVecEnv
from skillswitch.tasks.skills import SkillTask, observation_layout, observe

__all__ = ["TASK_NAMES", "SkillEnv", "SkillTask", "SkillVecEnv", "TaskConfig", "observation_layout", "observe", "task_config"]
