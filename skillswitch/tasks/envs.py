"""gymnasium adapters over the batched task core.

`SkillEnv` is one robot as a `gymnasium.Env`; `SkillVecEnv` is N robots as a
`gymnasium.vector.VectorEnv` with same-step autoreset (the final observation of
an episode that ended is in `infos["final_obs"]`, as SAC needs it to bootstrap
through time limits).  Both carry the unweighted reward terms in
`info["reward_terms"]` (names in `skillswitch.rewards.TERM_NAMES`).
"""
from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from skillswitch.robot.constants import CONTROL_HZ
from skillswitch.tasks.config import TaskConfig
from skillswitch.tasks.goal import GoalConfig, GoalTask
from skillswitch.tasks.skills import SkillTask


def _spaces(task: SkillTask | GoalTask) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, shape=(task.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(task.act_dim,), dtype=np.float32)
    return obs, act


class _OneRobotEnv(gymnasium.Env):
    """A gymnasium.Env over a batched task core of one robot."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(self, task, render_mode: str | None = None, width: int = 640, height: int = 480):
        self.config = task.config
        self.task = task
        self.observation_space, self.action_space = _spaces(self.task)
        self.render_mode = render_mode
        self._render_size = (height, width)
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.rng = np.random.default_rng(seed)
        obs = self.task.reset()
        return obs[0], {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.task.sim.models[0], *self._render_size)
        self._renderer.update_scene(self.task.sim.datas[0], camera="track")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class SkillEnv(_OneRobotEnv):
    """One A1 robot learning one skill (recovery, trot, pace, bound or gallop)."""

    def __init__(self, config: TaskConfig, render_mode: str | None = None, width: int = 640, height: int = 480):
        super().__init__(SkillTask(config, num=1), render_mode, width, height)

    def step(self, action):
        obs, reward, terminated, truncated, terms = self.task.step(np.asarray(action)[None])
        info = {"reward_terms": terms[0]}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info


class GoalEnv(_OneRobotEnv):
    """One A1 robot chasing a goal with any gait (the multi-skill task).

    `info` carries the reward components (names in `skillswitch.tasks.goal.COMPONENTS`)
    and the distance to the goal."""

    def __init__(self, config: GoalConfig, render_mode: str | None = None, width: int = 640, height: int = 480):
        super().__init__(GoalTask(config, num=1), render_mode, width, height)

    def step(self, action):
        obs, reward, terminated, truncated, comps, distance = self.task.step(np.asarray(action)[None])
        info = {"components": comps[0], "distance": float(distance[0])}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info


class SkillVecEnv(VectorEnv):
    """N A1 robots learning one skill, stepped as one batch."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, config: TaskConfig, num_envs: int):
        self.config = config
        self.task = SkillTask(config, num=num_envs)
        self.num_envs = self.task.num
        self.single_observation_space, self.single_action_space = _spaces(self.task)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.num_envs, self.task.obs_dim), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.num_envs, self.task.act_dim), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.task.rng = np.random.default_rng(seed)
        return self.task.reset(), {}

    def step(self, actions):
        obs, reward, terminated, truncated, terms = self.task.step(np.asarray(actions))
        infos = {"reward_terms": terms}
        done = np.flatnonzero(terminated | truncated)
        if len(done):
            infos["final_obs"] = obs.copy()
            infos["_final_obs"] = terminated | truncated
            obs = self.task.reset(done)
        return obs, reward, terminated, truncated, infos
