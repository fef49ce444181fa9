"""The training loop every SAC trainer runs (`learn.train`'s single skills, `learn.multiskill`'s
composite): a `Trainee` says what to train and log, `training_epochs` steps its robots, stores
their transitions, runs the updates they are owed and, every epoch, logs (`run_log.RunLog`),
exports and checkpoints (`run_checkpoints`).

Epochs are `epoch_steps` env steps; every epoch starts with all robots reset,
so a checkpoint at an epoch boundary is the learner, the replay buffer and the
random generators' states, and `--resume` continues exactly as an uninterrupted
run would.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable, Generator
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import yaml

from skillswitch.errors import SkillswitchError
from skillswitch.learn.run_checkpoints import has_checkpoint, learner_path, read_checkpoint, write_checkpoint
from skillswitch.learn.run_log import RunLog
from skillswitch.npzio import write_text_atomic

if TYPE_CHECKING:  # the learner (jax) is imported only when training starts
    from skillswitch.learn.sac_config import SACConfig
    from skillswitch.learn.train import TrainConfig

INIT_RUN = "init-run"   # where a first stage named by its run config trains, inside the run directory


def is_run_config(source: str | os.PathLike | None) -> bool:
    """Whether `init_from` names a first stage's run config rather than a trained run."""
    return source is not None and str(source).endswith((".yaml", ".yml"))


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
        # nanmean: with sac.policy_delay a call of fewer updates may hold no actor update (an epoch
        # of none leaves those metrics out rather than logging NaN)
        out.update({f"train/{k}": float(np.nanmean(v)) for k, v in self.learn.items() if np.isfinite(v).any()})
        return out


@runtime_checkable
class Trainee(Protocol):
    """What the training loop (`training_epochs`) trains: a task, an actor and what to log.

    `learn.train.SkillTrainee` (one single skill) and `learn.multiskill.MultiSkillTrainee` (the gating
    network over frozen experts, with CMA-ES) are the two; the loop only orchestrates."""

    name: str
    train: TrainConfig
    sac: SACConfig
    task: Any                          # a task core: obs_dim, act_dim, rng, reset(idx), step (tasks.runner)
    component_names: tuple[str, ...]   # the reward components the replay buffer keeps per transition
    extra_names: tuple[str, ...]       # further per-transition arrays (e.g. the distance to the goal)
    extra_shapes: dict[str, tuple[int, ...]]   # the shape of each extra that is not a scalar
    derived_names: tuple[str, ...]     # extras checkpoints leave out: `derive_extras` computes them again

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

    def derive_extras(self, columns: dict) -> dict:
        """The `derived_names` extras of stored transitions (`columns`: the replay's other fields by name)."""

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
                                   extra_names=trainee.extra_names, extra_shapes=trainee.extra_shapes,
                                   derive=trainee.derive_extras, derived_names=trainee.derived_names)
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
        if self.env_steps < tc.warmup_steps and tc.init_from is None:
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
                batches = self.replay.sample(self.rng, batch_size, tc.updates_per_call)
                self.policy = self._acting_copy(self.state, self.acting_device)
                self.state, metrics = self._update_many(self.state, self.trainee.prepare_batches(batches))
                for k, v in metrics.items():   # kept as arrays: reading one now would wait for the updates
                    self.stats.learn.setdefault(k, []).append(v)
                self.updates += tc.updates_per_call
                self.pending_updates -= tc.updates_per_call

    def progress(self, wall_s: float, summary: dict) -> dict:
        """What a checkpoint keeps besides the state and the buffer."""
        streams = {name: rng.bit_generator.state for name, rng in _task_streams(self.trainee.task).items()}
        return {"env_steps": self.env_steps, "updates": self.updates, "epoch": self.epoch,
                "pending_updates": self.pending_updates, **streams,
                "sample_rng": self.rng.bit_generator.state, "summary": summary,
                "wall_s": wall_s}

    def restore(self, out: Path) -> float:
        """Continue from the run's last readable checkpoint; returns the wall time already spent."""
        from skillswitch.learn import sac_io

        self.state, prog, trainee_state = read_checkpoint(out, self.state, sac_io.load_state, self.replay)
        self.env_steps, self.updates, self.epoch = prog["env_steps"], prog["updates"], prog["epoch"]
        # without its buffer a run refills it from the restored actor before updates resume
        self.pending_updates = prog["pending_updates"] if prog["replay_saved"] else 0.0
        for name, rng in _task_streams(self.trainee.task).items():
            rng.bit_generator.state = prog[name]
        self.rng.bit_generator.state = prog["sample_rng"]
        self.trainee.load_state_dict(trainee_state)
        self.summary = prog.get("summary", {})
        return prog["wall_s"]


def _task_streams(task) -> dict:
    """The training task's random streams a checkpoint keeps: the task core's; under deployment conditions
    theirs (`tasks.deployment` draws from a stream of its own, so the episodes stay as they are); and
    through sensors the noise's (`tasks.sensors.training_task`)."""
    from skillswitch.tasks.sensors import SensedTask

    core = task.task if isinstance(task, SensedTask) else task
    streams = {"task_rng": core.rng}
    if getattr(core, "deployment", None) is not None:
        streams["deployment_rng"] = core.deployment.rng
    if core is not task:
        streams["sensor_rng"] = task.rng
    return streams


def _start_learner(trainee: Trainee, out: Path, resume: bool) -> tuple[Learner, float]:
    """The run's learner, fresh, restored (`resume`) or warm-started (`train.init_from`), and the wall
    time already spent."""
    import jax

    from skillswitch.learn import sac_io

    tc = trainee.train
    learner = Learner(trainee, trainee.init_state(jax.random.PRNGKey(tc.seed)))
    if resume:
        return learner, learner.restore(out)
    if tc.init_from is not None:
        # a trainee may start from a shipped policy of its own kind (actor only), else from a learner
        from_policy = getattr(trainee, "start_from_policy", None)
        state = None if from_policy is None else from_policy(learner.state, tc.init_from)
        if state is None:
            source = learner_path(out / INIT_RUN if is_run_config(tc.init_from) else tc.init_from)
            state = sac_io.warm_start(learner.state, sac_io.load_learner(source, like=learner.state))
        learner.state = state
    return learner, 0.0


def _run_epoch(learner: Learner, log: RunLog) -> dict:
    """One epoch of the robots acting and the learner learning; its summary."""
    from skillswitch.tasks.runner import run

    trainee = learner.trainee
    tc, task = trainee.train, trainee.task

    def on_step(step) -> None:
        learner.learn_from(step)
        log.bar.update(tc.num_envs)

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
    return summary


def _training_epochs(trainee: Trainee, out: str | os.PathLike, resume: bool, progress_bar: bool,
                     position: int) -> Generator[dict | None, None, dict]:
    from skillswitch.learn import sac_io

    out, tc = Path(out), trainee.train
    _check_run_directory(trainee, out, resume)
    learner, wall_before = _start_learner(trainee, out, resume)
    # written once the run is known to start or resume: a failed --resume leaves the run as it was
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", yaml.safe_dump(trainee.config_dict(), sort_keys=False))
    log = RunLog(out, "env_steps", learner.env_steps, resume, total=tc.steps, unit="step", desc=f"train {trainee.name}",
                 progress_bar=progress_bar, position=position)
    summary: dict = learner.summary
    yield None
    t_start = time.perf_counter()
    while learner.env_steps < tc.steps:
        summary = _run_epoch(learner, log)
        wall_s = wall_before + time.perf_counter() - t_start
        log.write(learner.env_steps, {"epoch": learner.epoch, "wall_s": wall_s}, summary)
        if "episode/return" in summary:
            log.bar.set_postfix(trainee.postfix(summary))
        trainee.export(out, learner.state, learner.env_steps, learner.epoch)
        write_checkpoint(out, learner.epoch, learner.state, sac_io.save_state, learner.progress(wall_s, summary),
                         learner.replay if tc.save_replay else None, trainee.state_dict())
        yield summary
    log.close()
    return summary
