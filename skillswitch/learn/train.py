"""`skillswitch train SKILL`: SAC on one single-skill task, with logs, checkpoints and export.

A run directory holds:
  config.yaml          the resolved run config (skill, train, task, sac)
  tb/                  TensorBoard logs
  metrics.jsonl        one line of the same scalars per epoch (for figures and scripts)
  checkpoint/          `latest` names the newest complete checkpoint folder; the one before it is
                       kept too, so one unreadable checkpoint does not lose the run
  policy.npz, .json    the exported actor (framework-free, numpy only)

The training loop, its log and its checkpoints are `learn.loop`, `learn.run_log` and
`learn.run_checkpoints`, which the composite's trainer (`learn.multiskill`) shares.
"""
from __future__ import annotations

import json
import os
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from skillswitch.config import (boolean, build, field, integer, interval, load_run_file, number_in, optional_text,
                                positive, to_dict, validate)
from skillswitch.errors import SkillswitchError
from skillswitch.learn.loop import INIT_RUN, is_run_config, run_epochs, training_epochs
from skillswitch.learn.run_checkpoints import has_checkpoint, latest_checkpoint
from skillswitch.rewards import TERM_NAMES
from skillswitch.tasks.config import TASK_NAMES, TaskConfig, task_config

if TYPE_CHECKING:  # the learner (jax) is imported only when training starts
    from skillswitch.learn.sac_config import SACConfig

RECOVERY_GAMMA = 0.995  # paper: discount 0.995 for fall recovery, 0.955 for gaits


@dataclass(frozen=True)
class TrainConfig:
    steps: int = field(200_000, "total env steps (all robots together)", integer(1), "integer >= 1")
    num_envs: int = field(4, "robots stepped together", integer(1), "integer >= 1")
    # paper: 5000 steps per epoch = 20 episodes of 10 s
    epoch_steps: int = field(5000, "env steps per epoch (log, checkpoint, export)", integer(1), "integer >= 1")
    # A warm-started run's first updates would otherwise fit its critic, still valued on the first
    # stage's rewards, to the few hundred transitions of a fresh buffer (docs/experiments.md).
    warmup_steps: int = field(5000, "env steps before learning starts: uniform random actions, or with init_from "
                              "the warm-started policy's own", integer(0), "integer >= 0")
    updates_per_step: float = field(1.0, "SAC updates per env step (update-to-data ratio)", positive, "> 0")
    updates_per_call: int = field(50, "SAC updates per jitted call (lax.scan length)", integer(1), "integer >= 1")
    replay_size: int = field(1_000_000, "replay buffer capacity, transitions", integer(1), "integer >= 1")
    save_replay: bool = field(True, "store the replay buffer with each checkpoint (exact resume)", boolean, "true/false")
    seed: int = field(0, "seed of everything random in the run", integer(0), "integer >= 0")
    # Ours: a left-right symmetric task's transitions mirrored are transitions of the same task with
    # the same reward (tasks.symmetry): free data, and a push towards symmetric gaits.
    mirror_fraction: float = field(0.0, "fraction of each sampled batch replaced by its left-right mirror image "
                                   "(observations, actions; the reward is the same): for recovery and the gaits "
                                   "whose pattern is its own mirror image (trot, pace, bound)", number_in(0.0, 1.0),
                                   interval(0.0, 1.0))
    # Fine-tuning with changed rewards, or teaching a trained gait a new command input,
    # costs a fraction of training from scratch.
    init_from: str | None = field(
        None, "start from another run's learner (its directory, a checkpoint folder or a learner.npz): actor, "
        "critics and temperature; observation entries this run adds at the end get zero weights.  A run "
        "config (.yaml) instead names a first stage: `skillswitch train` trains it into OUT/init-run "
        "first (seeded alike), so one command retrains a staged recipe from scratch", optional_text,
        "null or a path")

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class RunConfig:
    skill: str
    train: TrainConfig
    task: TaskConfig
    sac: SACConfig

    def to_dict(self) -> dict:
        return {"skill": self.skill, "train": to_dict(self.train), "task": to_dict(self.task), "sac": self.sac.to_dict()}


def run_config(skill: str, path: str | os.PathLike | None = None, steps: int | None = None, seed: int | None = None) -> RunConfig:
    """The run config for `skill`: defaults, then the YAML file at `path`, then `steps`/`seed`."""
    from skillswitch.learn.sac_config import SACConfig

    if skill not in TASK_NAMES:
        raise SkillswitchError(f"unknown skill {skill!r}; valid skills: {', '.join(TASK_NAMES)}")
    data = load_run_file(path, ("train", "task", "sac"), keys=("skill",), steps=steps, seed=seed)
    if data.get("skill", skill) != skill:
        raise SkillswitchError(f"config {path} is for skill {data['skill']!r}, not {skill!r}")
    sac_values = {"gamma": RECOVERY_GAMMA if skill == "recovery" else SACConfig().gamma, **data["sac"]}
    return RunConfig(skill=skill, train=build(TrainConfig, data["train"]), task=task_config(skill, **data["task"]),
                     sac=SACConfig.from_dict(sac_values))


def _finished(out: Path, steps: int) -> bool:
    if not has_checkpoint(out):
        return False
    try:
        return json.loads((latest_checkpoint(out) / "progress.json").read_text())["env_steps"] >= steps
    except (OSError, json.JSONDecodeError, KeyError, TypeError):
        return False   # unreadable: resuming it says what is wrong, or falls back to the checkpoint before


class SkillTrainee:
    """The `Trainee` of one single-skill task and its MLP actor."""

    component_names = TERM_NAMES
    extra_names: tuple[str, ...] = ()
    extra_shapes: dict[str, tuple[int, ...]] = {}
    derived_names: tuple[str, ...] = ()

    def __init__(self, config: RunConfig):
        from skillswitch.tasks.sensors import training_task
        from skillswitch.tasks.skills import SkillTask, policy_metadata

        self.config = config
        self.name, self.train, self.sac = config.skill, config.train, config.sac
        self.task = training_task(SkillTask(config.task, num=config.train.num_envs, seed=config.train.seed))
        self.policy_meta = policy_metadata(self.task, config.to_dict())
        self.speed_target = config.task.speed_curriculum_start if config.task.speed_curriculum else None
        self.obs_mirror = None
        if config.train.mirror_fraction > 0:
            from skillswitch.tasks.symmetry import observation_mirror

            self.obs_mirror = observation_mirror(self.task.layout, self.task.pattern)
            if self.obs_mirror is None:
                raise SkillswitchError(f"train.mirror_fraction: the {config.skill} task is not its own mirror image "
                                       f"(its {config.task.gait} pattern has a lead leg); set it to 0")

    def config_dict(self) -> dict:
        return self.config.to_dict()

    def saved_config_dict(self, path: Path) -> dict:
        return run_config(self.config.skill, path).to_dict()

    def init_state(self, key):
        from skillswitch.learn import sac

        return sac.init(key, self.task.obs_dim, self.task.act_dim, self.sac)

    def epoch_start(self, env_steps: int) -> None:
        self.task.set_speed_target(self.speed_target)

    def behaviour(self, obs: np.ndarray, actions: np.ndarray, env_steps: int) -> np.ndarray:
        return actions

    def record(self, step):
        s = step.state
        matched = (s.foot_contact == step.info["desired_contact"]).all(axis=1).sum() if self.task.pattern else 0.0
        sums = {"gait/contact_match": float(matched), "gait/forward_speed": float(s.lin_vel_heading[:, 0].sum())}
        return step.info["reward_terms"], {}, sums

    def derive_extras(self, columns: dict) -> dict:
        return {}   # no derived extras

    def prepare_batches(self, batches: dict) -> dict:
        if self.obs_mirror is None:
            return batches
        from skillswitch.tasks.symmetry import mirror_rows

        return mirror_rows(batches, self.obs_mirror, self.train.mirror_fraction)

    def epoch_end(self, epoch: int, state, replay, summary: dict) -> dict:
        out = {} if self.task.target_velocity is None else {"task/target_speed": float(self.task.target_velocity[:, 0].mean())}
        if self.speed_target is not None:
            self.speed_target = self.config.task.next_speed_target(self.speed_target, summary["gait/forward_speed"])
        return out

    def export(self, out: Path, state, env_steps: int, epoch: int) -> None:
        from skillswitch.learn.sac_io import export_actor
        from skillswitch.policies.saved import save_policy

        save_policy(out, export_actor(state), {**self.policy_meta, "env_steps": env_steps, "epoch": epoch})

    def postfix(self, summary: dict) -> dict:
        return {"ret": f"{summary['episode/return']:.1f}", "match": f"{summary['gait/contact_match']:.2f}",
                "v": f"{summary['gait/forward_speed']:.2f}"}

    def state_dict(self) -> dict[str, np.ndarray]:
        return {} if self.speed_target is None else {"speed_target": np.asarray(self.speed_target)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        if "speed_target" in state:
            self.speed_target = float(state["speed_target"])

    def close(self) -> None:
        pass


def train(config: RunConfig, out: str | os.PathLike, resume: bool = False, progress_bar: bool = True,
          stage_steps: int | None = None) -> dict:
    """Train `config.skill` into run directory `out`; returns the last epoch's summary.

    If `train.init_from` is a run config, that first stage trains into `out/init-run`
    before this one starts from it (recursively, so a stage may have its own first
    stage), with this run's seed and, if `stage_steps` is given (the CLI's --steps),
    that many env steps; --resume continues whichever stage was interrupted."""
    return run_epochs(skill_epochs(config, out, resume, progress_bar, stage_steps))


def train_many(configs: list[RunConfig], out: str | os.PathLike, resume: bool = False, progress_bar: bool = True,
               stage_steps: int | None = None) -> dict[str, dict]:
    """Train several skills in one process, each into `out/<skill>` as `train` would, an epoch of
    each in turn; returns each skill's last summary.  Every run's directory is checked before
    any trains.  With `resume`, the runs that have a checkpoint continue and the others start."""
    out = Path(out)
    skills = [c.skill for c in configs]
    if len(set(skills)) != len(skills):
        raise SkillswitchError(f"each skill may be trained once per command, got {' '.join(skills)}")
    runs = {c.skill: skill_epochs(c, out / c.skill, resume and _started(out / c.skill, c), progress_bar, stage_steps,
                                  position=i) for i, c in enumerate(configs)}
    summaries: dict[str, dict] = {}
    try:
        for epochs in runs.values():
            next(epochs)   # set up: its directory checked, its learner built or restored
        while len(summaries) < len(runs):
            for skill, epochs in runs.items():
                if skill not in summaries:
                    try:
                        next(epochs)
                    except StopIteration as finished:
                        summaries[skill] = finished.value
    finally:
        for epochs in runs.values():
            epochs.close()
    return summaries


def _started(out: Path, config: RunConfig) -> bool:
    """Whether a run (or the first stage of its staged recipe) has a checkpoint to resume."""
    return has_checkpoint(out) or (is_run_config(config.train.init_from) and has_checkpoint(out / INIT_RUN))


def skill_epochs(config: RunConfig, out: str | os.PathLike, resume: bool = False, progress_bar: bool = True,
                 stage_steps: int | None = None, position: int = 0) -> Generator[dict | None, None, dict]:
    """`train` one epoch at a time: yields None once set up, then each epoch's summary (a staged
    recipe's first stage's epochs first); returns the last summary."""
    out = Path(out)
    if is_run_config(config.train.init_from):
        first = run_config(config.skill, config.train.init_from, steps=stage_steps, seed=config.train.seed)
        first_out = out / INIT_RUN
        started = has_checkpoint(first_out)
        if not _finished(first_out, first.train.steps):
            if started and not resume:
                raise SkillswitchError(f"{first_out} already holds a first stage; pass --resume to continue it")
            yield from skill_epochs(first, first_out, resume=started, progress_bar=progress_bar,
                                    stage_steps=stage_steps, position=position)
        resume = resume and has_checkpoint(out)  # interrupted between the stages
    return (yield from training_epochs(SkillTrainee(config), out, resume, progress_bar, position))


