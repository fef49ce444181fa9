"""Deterministic evaluation rollouts of a single-skill policy and their metrics.

All episodes run as one batch of robots (one episode per robot, no autoreset),
on seeds the training never uses, so `skillswitch eval` is reproducible and
cheap.  Metrics skip the first `warmup_s` seconds (the start from standstill)
except the return, the fall rate and the recovery figures.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Callable

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.gait_classifier import classify_gait
from skillswitch.robot.constants import CONTROL_HZ, GRAVITY
from skillswitch.tasks.config import TaskConfig
from skillswitch.tasks.deployment import NOMINAL, DeploymentConfig
from skillswitch.tasks.falls import ON_FEET_HOLD_STEPS, RECOVERY_DEADLINE_S, recovered_upright
from skillswitch.tasks.sensors import EXACT_SENSING
from skillswitch.tasks.runner import Step, run
from skillswitch.tasks.skills import SkillTask

DT = 1.0 / CONTROL_HZ

Policy = Callable[[np.ndarray], np.ndarray]
Wrap = Callable[[SkillTask], SkillTask]   # e.g. tasks.sensors.SensedTask around the task


@dataclass
class Rollout:
    """Per-step records, arrays of shape (T, N, ...); `alive` is False after an episode ended."""

    alive: np.ndarray
    fell: np.ndarray            # (N,) the episode ended by a fall / the robot is down at the end (recovery)
    reward: np.ndarray
    forward_speed: np.ndarray   # heading-frame forward velocity
    yaw_rate: np.ndarray        # rad/s
    foot_contact: np.ndarray
    desired_contact: np.ndarray | None
    power: np.ndarray           # sum_j |tau_j qdot_j|, W
    base_xy: np.ndarray         # (T + 1, N, 2), including the start
    tilt_deg: np.ndarray
    height: np.ndarray
    mass: float


def run_episodes(config: TaskConfig, policy: Policy, episodes: int, seed: int, wrap: Wrap | None = None,
                 on_step: Callable[[Step], None] | None = None) -> Rollout:
    """`episodes` deterministic episodes as one batch; `wrap(task)` may observe the task through
    sensors (`tasks.sensors.sensing`), `on_step` sees every step too."""
    task = SkillTask(config, num=episodes, seed=seed)
    task = wrap(task) if wrap is not None else task
    obs = task.reset()
    alive = np.ones(episodes, dtype=bool)
    rec = {k: [] for k in ("alive", "reward", "forward_speed", "yaw_rate", "foot_contact", "desired", "power", "xy", "tilt",
                           "height")}
    rec["xy"].append(task.sim.state.base_pos[:, :2].copy())
    fell = np.zeros(episodes, dtype=bool)

    def record(step: Step) -> None:
        s = step.state
        rec["alive"].append(alive.copy())
        rec["reward"].append(step.reward)
        rec["forward_speed"].append(s.lin_vel_heading[:, 0].copy())
        rec["yaw_rate"].append(s.yaw_rate.copy())
        rec["foot_contact"].append(s.foot_contact.copy())
        rec["desired"].append(step.info.get("desired_contact", task.desired_contact).copy())
        rec["power"].append(np.abs(s.joint_torque * s.joint_vel).sum(axis=1))
        rec["xy"].append(s.base_pos[:, :2].copy())
        rec["tilt"].append(np.rad2deg(s.tilt))
        rec["height"].append(s.base_pos[:, 2].copy())
        fell[:] |= step.terminated & alive
        alive[:] &= ~step.terminated
        if on_step is not None:
            on_step(step)

    run(task, lambda o, t: policy(o), config.episode_steps, obs=obs, on_step=record)
    if not config.terminate_on_fall:
        fell = task.fallen(task.sim.state)
    stack = {k: np.array(v) for k, v in rec.items()}
    return Rollout(
        alive=stack["alive"], fell=fell, reward=stack["reward"], forward_speed=stack["forward_speed"],
        yaw_rate=stack["yaw_rate"],
        foot_contact=stack["foot_contact"], desired_contact=stack["desired"] if task.pattern else None,
        power=stack["power"], base_xy=stack["xy"], tilt_deg=stack["tilt"], height=stack["height"],
        mass=float(task.sim.models[0].body_mass.sum()),
    )


def recovery_times(tilt_deg: np.ndarray, height: np.ndarray) -> np.ndarray:
    """(N,) time at which each robot began a 0.5 s upright hold completed within
    3 s of the start, NaN where it did not recover."""
    upright = recovered_upright(tilt_deg, height)
    hold = ON_FEET_HOLD_STEPS
    last_start = int(round(RECOVERY_DEADLINE_S / DT)) - hold
    times = np.full(upright.shape[1], np.nan)
    for n in range(upright.shape[1]):
        for start in range(0, last_start + 1):
            if upright[start:start + hold, n].all():
                times[n] = (start + 1) * DT  # records are taken after each step
                break
    return times


def metrics(config: TaskConfig, r: Rollout, warmup_s: float = 1.0) -> dict:
    warm = int(round(warmup_s / DT))
    alive = r.alive[warm:]
    n_alive = max(int(alive.sum()), 1)
    out = {
        "fall_rate": float(r.fell.mean()),
        "mean_episode_return": float((r.reward * r.alive).sum(axis=0).mean()),
        "mean_forward_speed": float((r.forward_speed[warm:] * alive).sum() / n_alive),
        "speed_target": config.target_speed if config.target_speed is not None else "max",
        "mean_yaw_rate": float((r.yaw_rate[warm:] * alive).sum() / n_alive),
    }
    if config.yaw_rate_command_range is not None:
        out["yaw_rate_command"] = config.yaw_rate_command_range[0]
    if config.speed_command_range is not None:
        out["speed_command"] = config.speed_command_range[0]
    if r.desired_contact is not None:
        match = (r.foot_contact == r.desired_contact).all(axis=2)[warm:]
        out["contact_match"] = float((match * alive).sum() / n_alive)
    else:
        out["contact_match"] = None
    votes = Counter()
    for n in range(r.alive.shape[1]):
        steps = np.flatnonzero(r.alive[:, n])
        steps = steps[steps >= warm]
        votes[classify_gait(r.foot_contact[steps, n], DT).gait if len(steps) > 2 * CONTROL_HZ else "none"] += 1
    out["gait"] = votes.most_common(1)[0][0]
    out["gait_votes"] = dict(votes)
    # mechanical cost of transport: positive and negative joint work over weight x distance
    end = np.array([np.flatnonzero(r.alive[:, n])[-1] + 1 if r.alive[:, n].any() else 0 for n in range(r.alive.shape[1])])
    distance = np.array([np.linalg.norm(r.base_xy[end[n], n] - r.base_xy[0, n]) for n in range(len(end))])
    work = (r.power * r.alive).sum(axis=0) * DT
    moved = distance > 0.5
    out["cost_of_transport"] = float(np.mean(work[moved] / (r.mass * GRAVITY * distance[moved]))) if moved.any() else None
    if config.name == "recovery":
        times = recovery_times(r.tilt_deg, r.height)
        ok = ~np.isnan(times)
        out["recovery_success_rate"] = float(ok.mean())
        out["mean_recovery_time_s"] = float(times[ok].mean()) if ok.any() else None
    out["warmup_s"] = warmup_s
    return out


def evaluation_config(policy, skill: str, friction: float = 1.0, push: float = 0.0, yaw_rate: float = 0.0,
                      deployment: DeploymentConfig = NOMINAL, speed: float | None = None) -> TaskConfig:
    """The task a saved `policy` was trained on, on a fixed floor of `friction`,
    with random pushes of `push` newtons, under the `deployment` conditions (by default
    the nominal model, whatever the policy was trained under; its sensing is the evaluation's
    `wrap`), for a turning expert the turn command fixed at `yaw_rate` rad/s and, for a
    speed-commanded expert, the speed command fixed at `speed` m/s (None: its target speed);
    raises if the policy is for another skill or observation layout, or a command lies outside
    the range it was trained on."""
    from skillswitch.policies.saved import check_compatible, trained_task_config

    check_compatible(policy, skill)
    overrides = {"friction_range": None, "payload_range": None, "friction": friction, "push_force": push,
                 "deployment": deployment, **EXACT_SENSING}
    if yaw_rate or policy.yaw_rate_command_range is not None:
        rate = _fixed_command(policy, "yaw_rate_command_range", yaw_rate, "yaw_rate", "turn command", "rad/s")
        overrides["yaw_rate_command_range"] = (rate, rate)
    if speed is not None or policy.speed_command_range is not None:
        target = trained_task_config(policy).target_speed if speed is None else speed
        command = _fixed_command(policy, "speed_command_range", target, "speed", "speed command", "m/s")
        overrides.update(speed_command_range=(command, command), target_speed=command)
    return trained_task_config(policy, **overrides)


def _fixed_command(policy, range_name: str, value: float, option: str, command: str, unit: str) -> float:
    """`value` as the fixed command of `policy`'s `range_name`, checked against the range it trained on."""
    trained = getattr(policy, range_name)
    if trained is None:
        raise SkillswitchError(f"policy {policy.path} was trained without a {command}; it cannot take {option}={value}")
    lo, hi = trained
    if not lo <= value <= hi:
        raise SkillswitchError(f"{option}={value} lies outside the {command}s policy {policy.path} was trained "
                               f"on, [{lo:g}, {hi:g}] {unit}")
    return float(value)


def evaluate(config: TaskConfig, policy: Policy, episodes: int = 20, seed: int = 1_000_000,
             wrap: Wrap | None = None) -> dict:
    """Roll out `episodes` deterministic episodes of `policy` and return the metrics (`wrap`: see `run_episodes`)."""
    rollout = run_episodes(config, policy, episodes, seed, wrap)
    return {"skill": config.name, "episodes": episodes, "seed": seed,
            "push_n": config.push_force, "friction": config.friction, **metrics(config, rollout)}
