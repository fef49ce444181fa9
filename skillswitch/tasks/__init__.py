"""Tasks: the five single-skill tasks and the multi-skill goal task, and their gymnasium adapters."""
from skillswitch.tasks.config import TASK_NAMES, TaskConfig, task_config
from skillswitch.tasks.envs import TaskEnv, TaskVecEnv
from skillswitch.tasks.goal import GoalConfig, GoalTask, goal_config
from skillswitch.tasks.layout import ObservationLayout, skill_layout
from skillswitch.tasks.skills import SkillTask, observe

__all__ = ["TASK_NAMES", "GoalConfig", "GoalTask", "goal_config", "SkillTask", "TaskConfig", "TaskEnv", "TaskVecEnv",
           "ObservationLayout", "observe", "skill_layout", "task_config"]
