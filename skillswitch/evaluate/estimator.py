"""`skillswitch eval estimator`: the learned velocity estimator against leg odometry and the truth.

Every gait expert runs deterministic episodes in its own task and the composite
goal episodes (a fifth of them starting fallen), all observed through the sensor
model; the policies act on the true velocity (this measures the estimator, not
the closed loop: for that, `eval SKILL --velocity estimated`).  Per gait, over
every step of every episode while it lasts: the estimator's RMSE per axis of
`lin_vel_heading`, leg odometry's (`sim.odometry`), and the estimator's largest
error.  `estimator_figure` plots estimate, odometry and truth over the composite's
showcase run, which gallops and is knocked over.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from skillswitch.config import to_dict
from skillswitch.learn.estimator import rmse
from skillswitch.policies.estimator import VelocityEstimator
from skillswitch.sim.odometry import LegOdometry
from skillswitch.tasks.goal import EXPERTS, GoalTask
from skillswitch.tasks.sensors import SensedTask, SensorConfig


class _Recorder:
    """Wraps a task in the sensors and keeps, per step and robot still in its episode, the
    estimate, the odometry and the truth of the snapshot the newest readings are of."""

    def __init__(self, estimator: VelocityEstimator, sensors: SensorConfig, seed: int):
        self.estimator, self.sensors, self.seed = estimator, sensors, seed
        self.rows = {"estimate": [], "odometry": [], "truth": [], "alive": []}

    def wrap(self, task):
        self.task = SensedTask(task, self.sensors, seed=self.seed)
        self.odometry = LegOdometry(task.num)
        self.alive = np.ones(task.num, bool)
        return self.task

    def on_step(self, step) -> None:
        readings = self.task.history[0]
        self.rows["estimate"].append(self.estimator(self.task.estimator_input()))
        self.rows["odometry"].append(self.odometry(readings))
        self.rows["truth"].append(readings.lin_vel_heading.copy())
        self.rows["alive"].append(self.alive.copy())
        self.alive &= ~step.terminated

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.array(v) for k, v in self.rows.items()}

    def errors(self) -> dict:
        a = self.arrays()
        alive = a["alive"]
        est, odo, truth = a["estimate"][alive], a["odometry"][alive], a["truth"][alive]
        return {"rmse": rmse(est, truth), "odometry_rmse": rmse(odo, truth),
                "max_abs_error": np.abs(est - truth).max(axis=0).tolist(), "steps": int(alive.sum())}


def evaluate_estimator(estimator: VelocityEstimator, policies: str | Path, episodes: int = 10, seed: int = 1_000_000,
                       sensors: SensorConfig | None = None) -> dict:
    """Per gait (the five experts and `multiskill`) the estimator's and odometry's errors."""
    from skillswitch.evaluate.multiskill import run_goal_episodes
    from skillswitch.evaluate.rollout import evaluation_config, run_episodes
    from skillswitch.policies.multiskill import load_multiskill, trained_goal_config
    from skillswitch.policies.saved import load_policy

    policies, sensors = Path(policies), sensors or SensorConfig()
    gaits = {}
    for k, name in enumerate(EXPERTS):
        policy = load_policy(policies / name)
        rec = _Recorder(estimator, sensors, seed + k)
        run_episodes(evaluation_config(policy, name), policy.act, episodes, seed, wrap=rec.wrap, on_step=rec.on_step)
        gaits[name] = rec.errors()
    composite = load_multiskill(policies / "multiskill")
    rec = _Recorder(estimator, sensors, seed + len(EXPERTS))
    config = trained_goal_config(composite)   # with its fallen starts: falls and recoveries
    task = rec.wrap(GoalTask(config, num=episodes, seed=seed))
    task.reset()
    run_goal_episodes(composite, task, config.episode_steps, on_step=rec.on_step)
    gaits["multiskill"] = rec.errors()
    return {"episodes": episodes, "seed": seed, "sensors": to_dict(sensors), "estimator": str(estimator.path),
            "gaits": gaits}


def estimator_figure(estimator: VelocityEstimator, policies: str | Path, png, sensors: SensorConfig | None = None,
                     seed: int = 0) -> Path:
    """Estimate, odometry and truth of each velocity axis over the composite's showcase run (a goal
    jumping away, so it trots, bounds and gallops, and a push that knocks it over)."""
    from skillswitch.evaluate.figures import _pyplot, save_figure
    from skillswitch.evaluate.showcase import _shade_down, showcase_run
    from skillswitch.policies.multiskill import load_multiskill

    rec = _Recorder(estimator, sensors or SensorConfig(), seed)
    run = showcase_run(load_multiskill(Path(policies) / "multiskill"), seed=seed, wrap=rec.wrap, on_step=rec.on_step)
    a = rec.arrays()
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    t = run["time"]
    for i, axis in enumerate(("forward vx", "lateral vy", "vertical vz")):
        ax = axes[i]
        ax.plot(t, a["truth"][:, 0, i], color="k", lw=1.4, label="truth")
        ax.plot(t, a["estimate"][:, 0, i], color="tab:blue", lw=1, label="estimator")
        ax.plot(t, a["odometry"][:, 0, i], color="tab:orange", lw=0.8, alpha=0.8, label="leg odometry")
        ax.set_ylabel(f"{axis}, m/s")
        lo, hi = a["truth"][:, 0, i].min(), a["truth"][:, 0, i].max()
        ax.set_ylim(lo - 0.3 * (hi - lo) - 0.2, hi + 0.3 * (hi - lo) + 0.2)   # odometry's spikes may leave the panel
    context = run["context"]
    for k, name in enumerate(("near", "mid", "far", "at_goal", "down")):
        axes[3].fill_between(t, 0, 1, where=context == name, step="pre", alpha=0.4, lw=0,
                             color=("tab:blue", "tab:orange", "tab:green", "tab:red", "0.5")[k], label=name)
    axes[3].set_yticks([])
    axes[3].set_ylabel("band")
    axes[3].set_xlabel("time, s")
    for ax in axes[:3]:
        _shade_down(ax, run)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=5, loc="upper left")
    axes[3].legend(fontsize=8, ncol=5, loc="upper left")
    axes[0].set_title("velocity estimate, leg odometry and truth: the composite's showcase run (near: trot, mid: bound, "
                      "far: gallop; knocked over halfway)", fontsize=9)
    return save_figure(fig, png)
