"""gymnasium adapters over the batched task cores (`SkillTask`, `GoalTask`).

`TaskEnv` is one robot as a `gymnasium.Env`; `TaskVecEnv` is N robots as a
`gymnasium.vector.VectorEnv`.  The vector env autoresets on the same step by
default (the final observation of an episode that ended is in
`infos["final_obs"]`, as SAC needs it to bootstrap through time limits), or on
the next step (`autoreset_mode="next_step"`, what gymnasium's vector wrappers
such as `NormalizeObservation` expect: the step after an episode ended returns
the new episode's first observation with reward 0).

Single skills carry the unweighted reward terms by name in `info["reward_terms"]`
(`skillswitch.rewards.TERM_NAMES`) and, for gaits, the reference
contact pattern the feet were compared with in `info["desired_contact"]`;
the goal task carries its reward
components by name in `info["components"]` (`skillswitch.tasks.goal.COMPONENTS`)
and the distance to the goal in `info["distance"]`.
"""
from __future__ import annotations

import os
import sys

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import CONTROL_HZ
from skillswitch.sim.viewer import PassiveViewer
from skillswitch.tasks.goal import GoalTask
from skillswitch.tasks.skills import SkillTask

RENDER_MODES = ("rgb_array", "human")
AUTORESET_MODES = {"same_step": AutoresetMode.SAME_STEP, "next_step": AutoresetMode.NEXT_STEP}


def _spaces(task: SkillTask | GoalTask) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, shape=(task.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(task.act_dim,), dtype=np.float32)
    return obs, act


def has_display() -> bool:
    """Whether a window can open (an X or Wayland display on Linux; assumed elsewhere)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _first_robot(infos: dict) -> dict:
    """The batched info of a one-robot task as that robot's: floats, rows, nested by name."""
    return {k: _first_robot(v) if isinstance(v, dict) else (float(v[0]) if v.ndim == 1 else v[0])
            for k, v in infos.items()}


def _zero_rows(infos: dict, rows: np.ndarray) -> dict:
    """A copy of the batched info with robots `rows` zeroed, nested by name."""
    out = {}
    for k, v in infos.items():
        if isinstance(v, dict):
            out[k] = _zero_rows(v, rows)
        else:
            out[k] = v.copy()
            out[k][rows] = 0
    return out


class TaskEnv(gymnasium.Env):
    """One A1 robot on a batched task core of one robot: a single skill or the goal task."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": CONTROL_HZ}

    def __init__(self, task: SkillTask | GoalTask, render_mode: str | None = None, width: int = 640, height: int = 480):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise SkillswitchError(f"unknown render_mode {render_mode!r}; valid: None, {', '.join(RENDER_MODES)}")
        if render_mode == "human" and not has_display():
            raise SkillswitchError("render_mode='human' opens the MuJoCo viewer and needs a display (DISPLAY is not "
                                   "set); use render_mode='rgb_array' for frames")
        self.config = task.config
        self.task = task
        self.observation_space, self.action_space = _spaces(self.task)
        self.render_mode = render_mode
        self._render_size = (height, width)
        self._renderer = None
        self._viewer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.rng = np.random.default_rng(seed)
        obs = self.task.reset()
        if self.render_mode == "human":
            self.render()
        return obs[0], {}

    def step(self, action):
        obs, reward, terminated, truncated, infos = self.task.step(np.asarray(action)[None])
        info = _first_robot(infos)
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self):
        """rgb_array: an (height, width, 3) frame from the tracking camera; human: the viewer, synced."""
        if self.render_mode == "human":
            return self._render_human()
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.task.sim.models[0], *self._render_size)
            except Exception as err:   # MuJoCo raises several types when no OpenGL backend works
                raise SkillswitchError(f"cannot render: no working OpenGL backend (MUJOCO_GL="
                                       f"{os.environ.get('MUJOCO_GL', 'unset')}): {str(err).splitlines()[0]}; "
                                       "install libEGL or OSMesa, or set MUJOCO_GL") from None
        self._renderer.update_scene(self.task.sim.datas[0], camera="track")
        return self._renderer.render()

    def _render_human(self) -> None:
        if self._viewer is None:
            self._viewer = PassiveViewer(self.task.sim.models[0], self.task.sim.datas[0])
        if self._viewer.is_running():
            self._viewer.sync()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


class TaskVecEnv(VectorEnv):
    """N A1 robots on one batched task core, stepped as one batch."""

    def __init__(self, task: SkillTask | GoalTask, autoreset_mode: str | AutoresetMode = "same_step"):
        modes = {**AUTORESET_MODES, **{m: m for m in AUTORESET_MODES.values()}}
        if autoreset_mode not in modes:
            raise SkillswitchError(f"unknown autoreset_mode {autoreset_mode!r}; valid: {', '.join(AUTORESET_MODES)}")
        self.metadata = {"autoreset_mode": modes[autoreset_mode], "render_modes": []}
        self.config = task.config
        self.task = task
        self.num_envs = self.task.num
        self.single_observation_space, self.single_action_space = _spaces(self.task)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.num_envs, self.task.obs_dim), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.num_envs, self.task.act_dim), dtype=np.float32)
        self._ended = np.zeros(self.num_envs, dtype=bool)   # next-step mode: episodes that ended on the last step

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.task.rng = np.random.default_rng(seed)
        self._ended[:] = False
        return self.task.reset(), {}

    def step(self, actions):
        obs, reward, terminated, truncated, infos = self.task.step(np.asarray(actions))
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            return self._next_step_reset(obs, reward, terminated, truncated, infos)
        done = terminated | truncated
        if done.any():
            infos["final_obs"] = obs.copy()
            infos["_final_obs"] = done
            obs = self.task.reset(np.flatnonzero(done))
        return obs, reward, terminated, truncated, infos

    def _next_step_reset(self, obs, reward, terminated, truncated, infos):
        """Robots whose episode ended on the previous step start a new one: their action was
        ignored, they return the new episode's first observation, reward 0, not done."""
        restart = np.flatnonzero(self._ended)
        terminated, truncated = terminated.copy(), truncated.copy()
        if len(restart):
            obs = self.task.reset(restart)
            reward = reward.copy()
            reward[restart] = 0.0
            terminated[restart] = truncated[restart] = False
            infos = _zero_rows(infos, restart)
        self._ended = terminated | truncated
        return obs, reward, terminated, truncated, infos
