"""`skillswitch train SKILL`: SAC on one single-skill task, with logs, checkpoints and export.

A run directory holds:
  config.yaml          the resolved run config (skill, train, task, sac)
  tb/                  TensorBoard logs
  metrics.jsonl        one line of the same scalars per epoch (for figures and scripts)
  checkpoint/          `latest` names the newest complete checkpoint folder; the one before it is
                       kept too, so one unreadable checkpoint does not lose the run
  policy.npz, .json    the exported actor (framework-free, numpy only)

Epochs are `epoch_steps` env steps; every epoch starts with all robots reset,
so a checkpoint at an epoch boundary is the learner, the replay buffer and the
random generators' states, and `--resume` continues exactly as an uninterrupted
run would.
"""
from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import yaml

from skillswitch import jsonio
from skillswitch.config import (boolean, build, field, integer, interval, load_run_file, number_in, optional_text,
                                positive, to_dict, validate)
from skillswitch.errors import SkillswitchError
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic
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
    warmup_steps: int = field(5000, "env steps of uniform random actions before learning starts", integer(0), "integer >= 0")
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


# ---------------------------------------------------------------- checkpoints
KEPT_CHECKPOINTS = 2


def _write_checkpoint(out: Path, epoch: int, state, replay, progress: dict, save_replay: bool,
                      trainee_state: dict[str, np.ndarray] | None = None, save_state=None) -> None:
    """Write checkpoint folder `epoch-N`, then point `latest` at it: a crash
    mid-write leaves `latest` on the previous complete checkpoint.  The newest
    KEPT_CHECKPOINTS complete folders stay.  `save_state(path, state)` writes the learner
    (default: SAC's; the velocity estimator's trainer passes its own)."""
    if save_state is None:
        from skillswitch.learn.sac import save_state

    root = out / "checkpoint"
    folder = root / f"epoch-{epoch:05d}"
    if folder.exists():
        shutil.rmtree(folder)
    save_state(folder / "learner.npz", state)
    if save_replay:
        save_npz_atomic(folder / "replay.npz", replay.state_dict())
    if trainee_state:
        save_npz_atomic(folder / "trainee.npz", trainee_state)
    write_text_atomic(folder / "progress.json", json.dumps(progress))
    write_text_atomic(root / "latest", folder.name)
    # every folder before this one was `latest` once, so it is complete
    older = sorted(p for p in root.glob("epoch-*") if p.name < folder.name)
    for old in older[:max(len(older) - (KEPT_CHECKPOINTS - 1), 0)]:
        shutil.rmtree(old, ignore_errors=True)


def has_checkpoint(out: Path) -> bool:
    """Whether run directory `out` holds a complete checkpoint (`checkpoint/latest` names one)."""
    return (out / "checkpoint" / "latest").is_file()


def _latest_checkpoint(out: Path) -> Path:
    if not has_checkpoint(out):
        raise SkillswitchError(f"nothing to resume: no checkpoint in {out}")
    folder = out / "checkpoint"
    return folder / (folder / "latest").read_text().strip()


def _resumable_checkpoints(out: Path) -> list[Path]:
    """The complete checkpoint folders of `out`, newest first: `latest`, then the ones before it."""
    newest = _latest_checkpoint(out)
    older = sorted((p for p in (out / "checkpoint").glob("epoch-*") if p.name < newest.name), reverse=True)
    return [newest, *older]


INIT_RUN = "init-run"   # where a first stage named by its run config trains, inside the run directory


def is_run_config(source: str | os.PathLike | None) -> bool:
    """Whether `init_from` names a first stage's run config rather than a trained run."""
    return source is not None and str(source).endswith((".yaml", ".yml"))


def _finished(out: Path, steps: int) -> bool:
    if not has_checkpoint(out):
        return False
    try:
        return json.loads((_latest_checkpoint(out) / "progress.json").read_text())["env_steps"] >= steps
    except (OSError, json.JSONDecodeError, KeyError, TypeError):
        return False   # unreadable: resuming it says what is wrong, or falls back to the checkpoint before


def learner_path(source: str | os.PathLike) -> Path:
    """The learner.npz that `init_from` names: a run directory, a checkpoint folder or the file itself."""
    source = Path(source)
    if source.is_file():
        return source
    if (source / "learner.npz").is_file():
        return source / "learner.npz"
    if has_checkpoint(source):
        return _latest_checkpoint(source) / "learner.npz"
    raise SkillswitchError(f"init_from {str(source)!r} is not a run directory, checkpoint folder or learner.npz")


def _read_checkpoint_folder(folder: Path, template, replay, load_state=None):
    if load_state is None:
        from skillswitch.learn.sac import load_state

    try:
        progress = json.loads((folder / "progress.json").read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise SkillswitchError(f"corrupt checkpoint {folder}: {err}") from None
    if not isinstance(progress, dict):
        raise SkillswitchError(f"corrupt checkpoint {folder}: progress.json is not an object")
    state = load_state(folder / "learner.npz", template)
    if progress.get("replay_saved"):
        replay.load_state_dict(load_npz(folder / "replay.npz"))
    trainee_state = load_npz(folder / "trainee.npz") if (folder / "trainee.npz").is_file() else {}
    return state, progress, trainee_state


def _read_checkpoint(out: Path, template, replay, load_state=None):
    """The newest checkpoint of `out` that reads back whole; says so on stderr when it
    had to fall back to an older one, and raises when none does.  `load_state(path, template)`
    reads the learner (default: SAC's)."""
    import sys

    errors = []
    for folder in _resumable_checkpoints(out):
        try:
            loaded = _read_checkpoint_folder(folder, template, replay, load_state)
        except SkillswitchError as err:
            errors.append(str(err))
            continue
        if errors:
            print(f"skillswitch: warning: {errors[0]}; resuming from {folder.name} instead", file=sys.stderr)
        return loaded
    raise SkillswitchError(f"no readable checkpoint in {out / 'checkpoint'}: {errors[0]}")


# ---------------------------------------------------------------- training
class EpochStats:
    """Running sums over one epoch for the logs: reward components, the trainee's
    per-step sums (divided by the robot-steps) and episode returns and lengths."""

    def __init__(self, component_names: tuple[str, ...], num_envs: int):
        self.returns, self.lengths = [], []
        self.components = dict.fromkeys(component_names, 0.0)
        self.sums: dict[str, float] = {}
        self.steps = 0
        self.learn: dict[str, list] = {}
        self.ep_return = np.zeros(num_envs)
        self.ep_length = np.zeros(num_envs, dtype=np.int64)

    def add_step(self, step, components: dict[str, np.ndarray], sums: dict[str, float]) -> None:
        """One `tasks.runner.Step`: its components by name and sums, and the returns of episodes it ends."""
        self.steps += len(step.reward)
        for name in self.components:
            self.components[name] += float(components[name].sum())
        for k, v in sums.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.ep_return += step.reward
        self.ep_length += 1
        done = np.flatnonzero(step.done)
        if len(done):
            self.returns.extend(self.ep_return[done].tolist())
            self.lengths.extend(self.ep_length[done].tolist())
            self.ep_return[done] = 0.0
            self.ep_length[done] = 0

    def summary(self) -> dict[str, float]:
        n = max(self.steps, 1)
        out = {f"reward_terms/{name}": v / n for name, v in self.components.items()}
        out.update({k: v / n for k, v in self.sums.items()})
        if self.returns:
            out["episode/return"] = float(np.mean(self.returns))
            out["episode/length"] = float(np.mean(self.lengths))
        # nanmean: with sac.policy_delay a call of fewer updates may hold no actor update, and before
        # sac.actor_start no epoch does (those metrics are left out, not logged as NaN)
        out.update({f"train/{k}": float(np.nanmean(v)) for k, v in self.learn.items() if np.isfinite(v).any()})
        return out


@runtime_checkable
class Trainee(Protocol):
    """What the training loop (`run_training`) trains: a task, an actor and what to log.

    `SkillTrainee` (one single skill) and `learn.multiskill.MultiSkillTrainee` (the gating
    network over frozen experts, with CMA-ES) are the two; the loop only orchestrates."""

    name: str
    train: TrainConfig
    sac: SACConfig
    task: Any                          # a task core: obs_dim, act_dim, rng, reset(idx), step (tasks.runner)
    component_names: tuple[str, ...]   # the reward components the replay buffer keeps per transition
    extra_names: tuple[str, ...]       # further per-transition arrays (e.g. the distance to the goal)

    def config_dict(self) -> dict:
        """The run config, as config.yaml holds it."""

    def saved_config_dict(self, path: Path) -> dict:
        """A run's config.yaml read back through today's defaults (for --resume checks)."""

    def init_state(self, key) -> Any:
        """A fresh SAC learner state."""

    def epoch_start(self, env_steps: int) -> None:
        """Called before each epoch's first step (every epoch starts with all robots reset)."""

    def behaviour(self, obs: np.ndarray, actions: np.ndarray, env_steps: int) -> np.ndarray:
        """The actions the robots take, given the learner's (SAC is off-policy: exploration may replace some)."""

    def record(self, step) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, float]]:
        """What the replay buffer and the logs keep of a `tasks.runner.Step`: reward components by
        name (`component_names`), extras by name and per-step sums for the logs."""

    def prepare_batches(self, batches: dict) -> dict:
        """Sampled batches as the update takes them (e.g. rewards relabelled)."""

    def epoch_end(self, epoch: int, state, replay, summary: dict) -> dict:
        """Summary additions at the end of an epoch (curricula, CMA-ES generations, expert weights)."""

    def export(self, out: Path, state, env_steps: int, epoch: int) -> None:
        """Write the run's policy files into `out`."""

    def postfix(self, summary: dict) -> dict:
        """What the progress bar shows."""

    def state_dict(self) -> dict[str, np.ndarray]:
        """Extra checkpoint state, as arrays."""

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore what `state_dict` gave."""

    def close(self) -> None:
        """Release workers; called however the run ends."""


class SkillTrainee:
    """The `Trainee` of one single-skill task and its MLP actor."""

    component_names = TERM_NAMES
    extra_names: tuple[str, ...] = ()

    def __init__(self, config: RunConfig):
        from skillswitch.tasks.skills import SkillTask, policy_metadata

        self.config = config
        self.name, self.train, self.sac = config.skill, config.train, config.sac
        self.task = SkillTask(config.task, num=config.train.num_envs, seed=config.train.seed)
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

    def prepare_batches(self, batches: dict) -> dict:
        if self.obs_mirror is None:
            return batches
        from skillswitch.tasks.symmetry import mirror_rows

        return mirror_rows(batches, self.obs_mirror, self.train.mirror_fraction)

    def epoch_end(self, epoch: int, state, replay, summary: dict) -> dict:
        out = {} if self.task.target_velocity is None else {"task/target_speed": float(self.task.target_velocity[0])}
        if self.speed_target is not None:
            self.speed_target = self.config.task.next_speed_target(self.speed_target, summary["gait/forward_speed"])
        return out

    def export(self, out: Path, state, env_steps: int, epoch: int) -> None:
        from skillswitch.learn import sac
        from skillswitch.policies.saved import save_policy

        save_policy(out, sac.export_actor(state), {**self.policy_meta, "env_steps": env_steps, "epoch": epoch})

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


def run_training(trainee: Trainee, out: str | os.PathLike, resume: bool = False, progress_bar: bool = True) -> dict:
    """SAC on `trainee` into run directory `out`; returns the last epoch's summary."""
    return run_epochs(training_epochs(trainee, out, resume, progress_bar))


def run_epochs(epochs: Generator[dict | None, None, dict], on_epoch: Callable[[dict], None] | None = None) -> dict:
    """Run a training generator to its end, calling `on_epoch` with each epoch's summary; its return value."""
    while True:
        try:
            summary = next(epochs)
        except StopIteration as finished:
            return finished.value
        if summary is not None and on_epoch is not None:
            on_epoch(summary)


def training_epochs(trainee: Trainee, out: str | os.PathLike, resume: bool = False, progress_bar: bool = True,
                    position: int = 0) -> Generator[dict | None, None, dict]:
    """SAC on `trainee` into run directory `out`, one epoch per step of the generator (None first,
    once set up); returns the last epoch's summary.  The trainee is closed however it ends."""
    try:
        return (yield from _training_epochs(trainee, out, resume, progress_bar, position))
    finally:
        trainee.close()


def _check_run_directory(trainee: Trainee, out: Path, resume: bool) -> None:
    """A fresh run needs an empty --out; a resumed one its own config.yaml, unchanged but for steps."""
    config_path = out / "config.yaml"
    if resume:
        if not config_path.is_file():
            raise SkillswitchError(f"nothing to resume: {config_path} does not exist")
        # the saved run read back through today's defaults, so keys added since compare equal
        saved, wanted = trainee.saved_config_dict(config_path), trainee.config_dict()
        saved["train"].pop("steps")  # a resumed run may be extended
        wanted["train"].pop("steps")
        if saved != wanted:
            raise SkillswitchError(f"--resume with settings that differ from {config_path} (only --steps may change)")
    elif has_checkpoint(out):
        raise SkillswitchError(f"{out} already holds a run; pass --resume to continue it or choose another --out")


class RunLog:
    """The run's curves: TensorBoard scalars (tb/) and metrics.jsonl, one row per epoch.  On a
    resume both are cut back to the checkpoint's env steps, so a resumed run's curves are an
    uninterrupted run's."""

    def __init__(self, out: Path, env_steps: int, resume: bool):
        from tensorboardX import SummaryWriter

        self.writer = SummaryWriter(str(out / "tb"), purge_step=env_steps if resume else None)
        self.path = out / "metrics.jsonl"
        rows = [json.loads(line) for line in self.path.read_text().splitlines()] if resume and self.path.exists() else []
        write_text_atomic(self.path, "".join(jsonio.dumps(r) + "\n" for r in rows if r["env_steps"] <= env_steps))

    def write(self, env_steps: int, epoch: int, wall_s: float, summary: dict) -> None:
        for k, v in summary.items():
            self.writer.add_scalar(k, v, env_steps)
        self.writer.flush()
        with open(self.path, "a") as f:
            f.write(jsonio.dumps({"env_steps": env_steps, "epoch": epoch, "wall_s": wall_s, **summary}) + "\n")

    def close(self) -> None:
        self.writer.close()


class Learner:
    """The learner's side of a run: the SAC state, the replay buffer, the sampling generator and
    the counters a checkpoint keeps.  `act` is the behaviour policy; `learn_from` stores a step
    and runs the updates it is owed (`train.updates_per_step` per robot-step, in calls of
    `updates_per_call`).

    Updates and acting overlap: each call of updates is dispatched asynchronously on JAX's
    first device, and the robots go on acting on the last device (`skillswitch` makes two CPU
    devices) with the actor as it was before that call, so the behaviour policy lags the
    learner by at most `updates_per_call` updates.  Every epoch starts acting with the
    learner's current actor, which is what a checkpoint holds, so a resumed run equals an
    uninterrupted one."""

    def __init__(self, trainee: Trainee, state):
        import jax

        from skillswitch.learn import sac
        from skillswitch.learn.replay import ReplayBuffer

        # bound once: act and learn_from run on every env step
        self._sample_action, self._update_many, self._fold_in = sac.act, sac.update_many, jax.random.fold_in
        tc, task = trainee.train, trainee.task
        self.trainee, self.state = trainee, state
        self.rng = np.random.default_rng([tc.seed, 1])
        self.replay = ReplayBuffer(tc.replay_size, task.obs_dim, task.act_dim, component_names=trainee.component_names,
                                   extra_names=trainee.extra_names)
        self.acting_device = jax.devices()[-1]
        self.act_key = jax.device_put(jax.random.PRNGKey(tc.seed + 1_000_003), self.acting_device)
        self._acting_copy = sac.acting_copy
        self.policy = None   # the acting copy of the actor; None: copy the current one at the next step
        self.env_steps = self.updates = self.epoch = 0
        self.pending_updates = 0.0
        self.stats: EpochStats | None = None
        self.summary: dict = {}   # the last epoch's (a restored checkpoint's)

    def act(self, obs: np.ndarray, t: int) -> np.ndarray:
        tc = self.trainee.train
        if self.env_steps < tc.warmup_steps:
            return self.rng.uniform(-1.0, 1.0, size=(tc.num_envs, self.trainee.task.act_dim)).astype(np.float32)
        if self.policy is None:
            self.policy = self._acting_copy(self.state, self.acting_device)
        key = self._fold_in(self.act_key, self.env_steps)
        actions = np.asarray(self._sample_action(self.policy, obs, key, deterministic=False))
        return self.trainee.behaviour(obs, actions, self.env_steps)

    def learn_from(self, step) -> None:
        tc, batch_size = self.trainee.train, self.trainee.sac.batch_size
        components, extras, sums = self.trainee.record(step)
        self.replay.add_batch(step.obs, step.action, step.reward, step.next_obs, step.terminated,
                              reward_components=components, **extras)
        self.stats.add_step(step, components, sums)
        self.env_steps += tc.num_envs
        if self.env_steps >= tc.warmup_steps and len(self.replay) >= batch_size:
            self.pending_updates += tc.num_envs * tc.updates_per_step
            while self.pending_updates >= tc.updates_per_call:
                batches = self.replay.sample(self.rng, batch_size, tc.updates_per_call, n_step=self.trainee.sac.n_step,
                                             gamma=self.trainee.sac.gamma, stride=tc.num_envs)
                self.policy = self._acting_copy(self.state, self.acting_device)
                self.state, metrics = self._update_many(self.state, self.trainee.prepare_batches(batches))
                for k, v in metrics.items():   # kept as arrays: reading one now would wait for the updates
                    self.stats.learn.setdefault(k, []).append(v)
                self.updates += tc.updates_per_call
                self.pending_updates -= tc.updates_per_call

    def progress(self, wall_s: float, summary: dict) -> dict:
        """What a checkpoint keeps besides the state and the buffer."""
        tc = self.trainee.train
        return {"env_steps": self.env_steps, "updates": self.updates, "epoch": self.epoch,
                "pending_updates": self.pending_updates, "task_rng": self.trainee.task.rng.bit_generator.state,
                "sample_rng": self.rng.bit_generator.state, "replay_saved": tc.save_replay, "summary": summary,
                "wall_s": wall_s}

    def restore(self, out: Path) -> float:
        """Continue from the run's last readable checkpoint; returns the wall time already spent."""
        self.state, prog, trainee_state = _read_checkpoint(out, self.state, self.replay)
        self.env_steps, self.updates, self.epoch = prog["env_steps"], prog["updates"], prog["epoch"]
        # without its buffer a run refills it from the restored actor before updates resume
        self.pending_updates = prog["pending_updates"] if prog["replay_saved"] else 0.0
        self.trainee.task.rng.bit_generator.state = prog["task_rng"]
        self.rng.bit_generator.state = prog["sample_rng"]
        self.trainee.load_state_dict(trainee_state)
        self.summary = prog.get("summary", {})
        return prog["wall_s"]


def _training_epochs(trainee: Trainee, out: str | os.PathLike, resume: bool, progress_bar: bool,
                     position: int) -> Generator[dict | None, None, dict]:
    import jax
    from tqdm import tqdm

    from skillswitch.learn import sac
    from skillswitch.tasks.runner import run

    out = Path(out)
    tc, task = trainee.train, trainee.task
    _check_run_directory(trainee, out, resume)
    learner = Learner(trainee, trainee.init_state(jax.random.PRNGKey(tc.seed)))
    wall_before = 0.0
    if resume:
        wall_before = learner.restore(out)
    elif tc.init_from is not None:
        # a trainee may start from a shipped policy of its own kind (actor only), else from a learner
        from_policy = getattr(trainee, "start_from_policy", None)
        state = None if from_policy is None else from_policy(learner.state, tc.init_from)
        if state is None:
            source = learner_path(out / INIT_RUN if is_run_config(tc.init_from) else tc.init_from)
            state = sac.warm_start(learner.state, sac.load_learner(source, like=learner.state))
        learner.state = state
    # written once the run is known to start or resume: a failed --resume leaves the run as it was
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", yaml.safe_dump(trainee.config_dict(), sort_keys=False))
    log = RunLog(out, learner.env_steps, resume)
    bar = tqdm(total=tc.steps, initial=learner.env_steps, unit="step", disable=not progress_bar, dynamic_ncols=True,
               desc=f"train {trainee.name}", position=position)
    summary: dict = learner.summary
    yield None
    t_start = time.perf_counter()

    def on_step(step) -> None:
        learner.learn_from(step)
        bar.update(tc.num_envs)

    while learner.env_steps < tc.steps:
        trainee.epoch_start(learner.env_steps)
        learner.stats = EpochStats(trainee.component_names, tc.num_envs)
        learner.policy = None
        epoch_end = min((learner.epoch + 1) * tc.epoch_steps, tc.steps)
        t0, updates0 = time.perf_counter(), learner.updates
        run(task, learner.act, -(-(epoch_end - learner.env_steps) // tc.num_envs), obs=task.reset(), on_step=on_step,
            autoreset=True)
        learner.epoch += 1
        elapsed = time.perf_counter() - t0
        summary = learner.stats.summary()
        summary["perf/env_steps_per_s_incl_learning"] = learner.stats.steps / elapsed
        summary["perf/updates_per_s"] = (learner.updates - updates0) / elapsed
        summary["train/updates"] = learner.updates
        summary.update(trainee.epoch_end(learner.epoch, learner.state, learner.replay, summary))
        wall_s = wall_before + time.perf_counter() - t_start
        log.write(learner.env_steps, learner.epoch, wall_s, summary)
        if "episode/return" in summary:
            bar.set_postfix(trainee.postfix(summary))
        trainee.export(out, learner.state, learner.env_steps, learner.epoch)
        _write_checkpoint(out, learner.epoch, learner.state, learner.replay, learner.progress(wall_s, summary),
                          tc.save_replay, trainee.state_dict())
        yield summary
    bar.close()
    log.close()
    return summary
