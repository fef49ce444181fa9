"""The five single-skill tasks as one batched core: observation, reward,
termination and resets for N robots, each a function of RobotState + task state.

The gymnasium adapters in `skillswitch.tasks.envs` wrap this core; the learner
uses it directly (N robots in one object).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from skillswitch import rewards
from skillswitch.gaits import PhaseClock, pattern, phase_features
from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import CONTROL_HZ, NOMINAL_POSE, NUM_JOINTS
from skillswitch.sim.physics import A1Batch, RobotState
from skillswitch.tasks.pushes import RandomPushes
from skillswitch.tasks.config import TaskConfig
from skillswitch.tasks.deployment import deployment_conditions, preset_name
from skillswitch.tasks.falls import is_fallen
from skillswitch.tasks.layout import skill_layout, write_state

DT = 1.0 / CONTROL_HZ
def observe(s: RobotState, phase: np.ndarray | None, yaw_rate_command: np.ndarray | None = None,
            previous_action: np.ndarray | None = None, speed_command: np.ndarray | None = None,
            desired_contact: np.ndarray | None = None) -> np.ndarray:
    """The paper's actor input, in `skill_layout`'s blocks: gravity in the base frame (3), base
    angular velocity in the base frame (3), base linear velocity in the heading frame (3),
    joint positions relative to the nominal pose (12), for periodic skills the clock
    (sin 2 pi phi, cos 2 pi phi) (2) and if asked the pattern's feet down at phi (4, 1 down), for
    turning experts the commanded yaw rate, rad/s (1), for speed-commanded experts the commanded
    forward speed, m/s (1), and if asked the previous action (12)."""
    layout = skill_layout(phase is not None, yaw_rate_command is not None, previous_action is not None,
                          speed_command is not None, desired_contact is not None)
    obs = np.empty((s.num, layout.dim), dtype=np.float32)
    write_state(obs, layout, s)
    slices = layout.slices
    if phase is not None:
        phase_features(phase, out=obs[:, slices["phase_sin_cos"]])
    if desired_contact is not None:
        obs[:, slices["desired_contact"]] = desired_contact
    if yaw_rate_command is not None:
        obs[:, slices["yaw_rate_command"]] = yaw_rate_command[:, None]
    if speed_command is not None:
        obs[:, slices["speed_command"]] = speed_command[:, None]
    if previous_action is not None:
        obs[:, slices["previous_action"]] = previous_action
    return obs


def joint_targets(actions: np.ndarray, action_scale: np.ndarray, num: int) -> np.ndarray:
    """Desired joint positions of `num` robots: nominal pose + action_scale * clip(action, -1, 1)
    (MuJoCo then clamps them to the joint ranges).  Where actions enter the simulation: a
    wrong shape or a NaN / infinite action raises here, not as NaN rewards later."""
    actions = np.asarray(actions)
    if actions.shape != (num, NUM_JOINTS) or actions.dtype.kind not in "biuf":
        raise SkillswitchError(f"actions must be numbers of shape ({num}, {NUM_JOINTS}), got {actions.dtype} "
                               f"of shape {actions.shape}")
    # one argument type, one compile: float32 policy actions and float64 ones alike
    targets, finite = _joint_targets(np.ascontiguousarray(actions, np.float64), action_scale, NOMINAL_POSE)
    if not finite:
        bad = np.flatnonzero(~np.isfinite(actions).all(axis=1)).tolist()
        raise SkillswitchError(f"actions must be finite; robot(s) {bad} got NaN or infinite values")
    return targets


@njit(cache=True)
def _joint_targets(actions, action_scale, nominal):
    """`joint_targets`' mapping in one compiled call, and whether every action is finite."""
    targets = np.empty(actions.shape)
    finite = True
    for i in range(actions.shape[0]):
        for j in range(actions.shape[1]):
            a = actions[i, j]
            finite = finite and math.isfinite(a)
            targets[i, j] = min(max(a, -1.0), 1.0) * action_scale[j] + nominal[j]
    return targets, finite


@njit(cache=True)
def count_step(steps, episode_steps):
    """steps += 1, and whether each robot's episode is then at its time limit, in one compiled call:
    numpy's integer loops are code that runs nowhere else in a step, cold after the physics."""
    truncated = np.empty(steps.shape[0], dtype=np.bool_)
    for i in range(steps.shape[0]):
        steps[i] += 1
        truncated[i] = steps[i] >= episode_steps
    return truncated


class SkillTask:
    """N robots doing one single-skill task."""

    def __init__(self, config: TaskConfig, num: int = 1, seed: int | None = None):
        self.config = config
        self.num = int(num)
        self.rng = np.random.default_rng(seed)
        self.sim = A1Batch(self.num, friction=config.friction)
        self.pattern = pattern(config.gait, config.gait_duty) if config.gait else None
        self.clock = PhaseClock(self.num, config.gait_period, DT) if self.pattern else None
        self.action_scale = np.tile(np.asarray(config.action_scale), 4)
        self.nominal_feet_base = self._nominal_feet_base()
        self.cos_fall_tilt = np.cos(np.deg2rad(config.fall_tilt_deg))
        self.yaw_rate_command = np.zeros(self.num) if config.yaw_rate_command_range is not None else None
        self.act_dim = NUM_JOINTS
        self.previous_action = np.zeros((self.num, self.act_dim))
        self.action_before_previous = np.zeros((self.num, self.act_dim))
        self.layout = skill_layout(self.pattern is not None, self.yaw_rate_command is not None,
                                   config.observe_previous_action, config.speed_command_range is not None,
                                   config.observe_desired_contact)
        self.obs_dim = self.layout.dim
        self.steps = np.zeros(self.num, dtype=np.int64)
        self.pushes = (RandomPushes(self.num, config.push_force, config.push_duration_s, config.push_interval_s, self.rng)
                       if config.push_force > 0 else None)
        self.desired_contact = np.zeros((self.num, 4), dtype=bool)
        self.reward = rewards.WeightedSum(config.weights, rewards.TERM_NAMES)
        self._all_terms = rewards.term_slots(rewards.TERM_NAMES)
        # the yaw rate the yaw-rate term tracks: the turn command, else 0 (hold the heading)
        self._yaw_rate_target = self.yaw_rate_command if self.yaw_rate_command is not None else np.zeros(self.num)
        self.set_speed_target(None)   # target_velocity, and the terms' references but the step's (`references`)
        self._never = np.zeros(self.num, dtype=bool)
        self._never.setflags(write=False)
        self.deployment = deployment_conditions(config.deployment, self.sim, self.rng)

    @property
    def speed_command(self) -> np.ndarray | None:
        """Each robot's forward-speed command, None without `speed_command_range`: a view of
        `target_velocity`'s column 0, so the command observed is the speed the velocity term tracks."""
        return self.target_velocity[:, 0] if self.config.speed_command_range is not None else None

    def set_speed_target(self, speed: float | None) -> None:
        """The forward speed the velocity term tracks from now on (None: the config's target_speed, or
        each robot's speed command), and `references`, the terms' rewards.TermReferences at it
        (`term_references` adds the step's)."""
        c = self.config
        speed = c.target_speed if speed is None else speed
        # (N, 3), each robot's; a speed command is its column 0 (`speed_command`), drawn at every reset
        self.target_velocity = None if speed is None else np.tile([speed, 0.0, 0.0], (self.num, 1))
        gait = self.pattern is not None
        self.references = rewards.TermReferences(
            action=self.previous_action, previous_action=self.previous_action,
            action_before_previous=self.action_before_previous, desired_contact=self.desired_contact,
            nominal_feet_base=self.nominal_feet_base,
            # read only while tracking a speed: zeros while maximizing it
            target_velocity=np.zeros((self.num, 3)) if self.target_velocity is None else self.target_velocity,
            yaw_rate_target=self._yaw_rate_target, height_target=c.base_height_target,
            swing_height=c.foot_swing_height, speed_cap=c.speed_cap,
            # floats, whatever the YAML wrote: an int would compile every term again (`rewards._one_type`)
            velocity_alpha=float(c.velocity_alpha), foot_placement_alpha=float(c.foot_placement_alpha),
            foot_placement_upright=c.foot_placement_upright,
            heading_frame=self.yaw_rate_command is not None or c.speed_command_range is not None,
            maximize_speed=self.target_velocity is None,
            feet_under_trunk=gait, track_contact=gait, per_foot_contact=c.per_foot_contact_reward)

    def _nominal_feet_base(self) -> np.ndarray:
        s = self.sim.state  # robots start standing in the nominal pose
        return (s.foot_pos[0] - s.base_pos[0]) @ s.base_rot[0]

    # ---------------------------------------------------------------- resets
    def reset(self, idx=None) -> np.ndarray:
        """Reset robots `idx` (default: all) and return every robot's observation."""
        idx = np.arange(self.num) if idx is None else np.atleast_1d(idx)
        c = self.config
        if c.friction_range is not None:
            self.sim.set_friction(idx, self.rng.uniform(*c.friction_range, size=len(idx)))
        if c.payload_range is not None:
            self.sim.set_payload(idx, self.rng.uniform(*c.payload_range, size=len(idx)))
        if self.deployment is not None:
            self.deployment.reset(idx)
        if c.reset == "fallen":
            self.sim.reset_fallen(idx, self.rng, drop_height=c.drop_height, settle_s=c.settle_s)
        else:
            self.sim.reset_standing(idx, self.rng, joint_noise=c.reset_joint_noise)
        if self.clock is not None:
            self.clock.reset(idx, self.rng.uniform(size=len(idx)) if c.random_initial_phase else 0.0)
            self.desired_contact[idx] = self.pattern.desired_contact(self.clock.phase[idx])
        self.steps[idx] = 0
        self.previous_action[idx] = 0.0  # the nominal pose's action
        self.action_before_previous[idx] = 0.0
        if self.pushes is not None:
            self.pushes.reset(idx)
        if self.yaw_rate_command is not None:
            self.yaw_rate_command[idx] = self.rng.uniform(*c.yaw_rate_command_range, size=len(idx))
        if self.speed_command is not None:
            self.speed_command[idx] = self.rng.uniform(*c.speed_command_range, size=len(idx))
        return self.observe(self.sim.state)

    def observe(self, s: RobotState) -> np.ndarray:
        """(N, obs_dim) observation of state `s` (the robots' current state after a step or reset)."""
        # desired_contact is the pattern at the clock's phase now: the phase the next action is for
        return observe(s, None if self.clock is None else self.clock.phase, self.yaw_rate_command,
                       self.previous_action if self.config.observe_previous_action else None, self.speed_command,
                       self.desired_contact if self.config.observe_desired_contact else None)

    # ---------------------------------------------------------------- stepping
    def reward_terms(self, s: RobotState, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Table 1's terms and the action rate by name (rewards.TERM_NAMES), unweighted, (N,) each."""
        return dict(zip(rewards.TERM_NAMES, self.term_table(s, np.asarray(actions))))

    def term_table(self, s: RobotState, actions: np.ndarray) -> np.ndarray:
        """`reward_terms` as one (len(TERM_NAMES), N) table, rows in TERM_NAMES' order."""
        return rewards.term_table(s, self.term_references(actions), self._all_terms)

    def term_references(self, actions: np.ndarray) -> rewards.TermReferences:
        """What this task's terms compare the state after `actions` with: its Table 1 variants and references."""
        return self.references.at_step(actions, self.previous_action, self.action_before_previous, self.desired_contact)

    def fallen(self, s: RobotState) -> np.ndarray:
        return is_fallen(s, self.cos_fall_tilt)

    def step(self, actions: np.ndarray):
        """One policy step for all robots.  Returns obs (N, obs_dim), reward (N,),
        terminated (N,), truncated (N,) and info: "reward_terms" (the terms by name) and, for
        gaits, "desired_contact" (N, 4), the pattern at the phase the action was
        taken for, which the contact reward compared the feet with; the clock then
        advances for the next observation."""
        if self.pushes is not None:
            self.pushes.apply(self.sim, self.steps)
        actions = np.asarray(actions)
        s = self.sim.step(joint_targets(actions, self.action_scale, self.num))
        truncated = count_step(self.steps, self.config.episode_steps)
        table = self.term_table(s, actions)
        self.action_before_previous = self.previous_action
        self.previous_action = np.array(actions, dtype=float)
        info = {"reward_terms": dict(zip(rewards.TERM_NAMES, table))}
        if self.clock is not None:
            info["desired_contact"] = self.desired_contact
            self.desired_contact = self.pattern.desired_contact(self.clock.advance())
        if self.config.terminate_on_fall:
            terminated = self.fallen(s)
            truncated &= ~terminated
        else:
            terminated = self._never
        return self.observe(s), self.reward(table), terminated, truncated, info


def policy_metadata(task: SkillTask, run_config: dict | None = None) -> dict:
    """What a saved policy of this task needs to run without skillswitch's
    learner: observation layout, action mapping, gait clock, simulator."""
    from skillswitch import __version__
    from skillswitch.config import to_dict
    from skillswitch.robot.constants import JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, KD, KP, PHYSICS_HZ, TORQUE_LIMIT

    c = task.config
    return {
        "skill": c.name,
        "obs_dim": task.obs_dim,
        "act_dim": task.act_dim,
        "observation_layout": task.layout.to_list(),
        # the actor (policy.npz): an MLP with this activation between layers, its last layer the
        # pre-tanh Gaussian as [mean | log_std] (policies.gaussian)
        "activation": "relu",
        "output_layout": [["mean", task.act_dim], ["log_std", task.act_dim]],
        "action": {
            "mapping": "q_desired = clip(nominal + scale * clip(action, -1, 1), joint_lower, joint_upper)",
            "joint_names": list(JOINT_NAMES),
            "nominal": NOMINAL_POSE.tolist(),
            "scale": task.action_scale.tolist(),
            "joint_lower": JOINT_LOWER.tolist(),
            "joint_upper": JOINT_UPPER.tolist(),
            "squash": "tanh",
        },
        "gait": None if task.pattern is None else {
            "pattern": task.pattern.name, "offsets_fr_fl_rr_rl": list(task.pattern.offsets),
            "duty": task.pattern.duty, "period_s": c.gait_period,
            "phase_features": "(sin 2 pi phi, cos 2 pi phi), phi advancing dt / period per policy step",
        },
        "sim": {"control_hz": CONTROL_HZ, "physics_hz": PHYSICS_HZ, "kp": float(KP[0]), "kd": float(KD[0]),
                "torque_limit_nm": float(TORQUE_LIMIT[0]), "deployment": preset_name(c.deployment)},
        "task_config": to_dict(c),
        "run_config": run_config,
        "code_version": __version__,
    }
