"""`skillswitch train-multiskill`: SAC on the gating network over five frozen experts, with
CMA-ES moving the gait switch distances (x1, x2) as training goes.

The same training loop as the single skills (`loop.training_epochs`) with a
`MultiSkillTrainee`:
  - the task is the goal task (`tasks.goal.GoalTask`), its phase clocks those the
    experts were trained with;
  - the actor is the composite (`learn.composite_actor`): only the gating network
    learns, the experts ride in the learner state as frozen data;
  - the replay buffer keeps each transition's reward components and distance to
    the goal, and every sampled batch is relabelled for the current thresholds
    (older transitions were collected under older ones); it also keeps the frozen
    experts' Gaussians on the observation and the next (`actor_inputs`,
    `next_actor_inputs`), computed once per transition, which the update takes
    instead of running the experts on every sampled batch;
  - every `switch.rl_iterations_per_generation` epochs one CMA-ES generation runs
    (`learn.switching`): each candidate is scored on the objective `switch.fitness`
    over E evaluation episodes, either of the current policy told its thresholds
    (`switch.candidate_fitness: rollout`, for a gating network that observes them)
    or of a branch of the learner trained K updates on one shared draw of replay
    batches relabelled for its thresholds (`branch_and_train`); training goes on
    with the generation's thresholds. Candidates run serially, in local processes
    or as Ray tasks.
A run directory holds what a single-skill run holds, with `gating.npz` +
`multiskill.json` (the exported composite, `policies.multiskill`) instead of
`policy.*`, and `cma_history.json`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from skillswitch.config import build, field, interval, load_run_file, load_yaml, number_in, to_dict, validate
from skillswitch.errors import SkillswitchError
from skillswitch.learn.executors import EXECUTORS, make_executor
from skillswitch.learn.fitness import BranchAndTrainFitness, RolloutFitness
from skillswitch.learn.replay import named_components
from skillswitch.learn.switching import HISTORY_FILE, SwitchSearch, SwitchSearchConfig
from skillswitch.learn.train import TrainConfig, is_run_config, run_epochs, training_epochs
from skillswitch.policies.composite import expert_inputs, packed_expert_gaussians
from skillswitch.policies.mcp import WEIGHTINGS
from skillswitch.policies.multiskill import expert_clocks, expert_features, expert_hashes, load_experts
from skillswitch.tasks.goal import COMPONENTS, EXPERTS, GoalConfig, GoalTask, goal_bearing, relabel
from skillswitch.tasks.runner import Step
from skillswitch.tasks.sensors import training_task
from skillswitch.tasks.skills import DT

SECTIONS = ("train", "goal", "sac", "composite", "switch")


def _is_hidden(x) -> bool:
    return isinstance(x, tuple) and len(x) >= 1 and all(isinstance(v, int) and v >= 1 for v in x)


def _is_duration_range(x) -> bool:
    return (isinstance(x, tuple) and len(x) == 2 and all(isinstance(v, (int, float)) for v in x)
            and 0 < x[0] <= x[1])


@dataclass(frozen=True)
class CompositeConfig:
    # Paper: gating network 2 x 256 ReLU, softmax over the five experts.
    gating_hidden: tuple[int, ...] = field((256, 256), "gating network hidden widths", _is_hidden, "widths >= 1")
    weighting: str = field("product", "MCP weighting: product (precision-weighted, correct) or paper (as printed)",
                           lambda x: x in WEIGHTINGS, " or ".join(WEIGHTINGS))
    # Ours: the gating gradient only compares actions near the composite's, so a gating that
    # starts on one expert rarely tries another where it would pay (a first run stayed on pace
    # everywhere).  SAC is off-policy: segments acted by one expert alone put every skill in
    # every situation into the replay, and the critic can then rate them.
    expert_exploration: float = field(0.0, "long-run fraction of training steps acted by one randomly chosen expert "
                                      "alone (its own stochastic action), in segments", number_in(0.0, 1.0, hi_open=True),
                                      interval(0.0, 1.0, hi_open=True))
    exploration_segment_s: tuple[float, float] = field((1.0, 3.0), "range of an exploration segment's length, s "
                                                       "(uniform)", _is_duration_range, "(lo, hi) with 0 < lo <= hi")

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class MultiSkillRunConfig:
    experts: str              # directory holding recovery/, trot/, pace/, bound/, gallop/
    expert_sha256: dict       # each expert's policy file hashes: a resumed run must compose the same experts
    train: TrainConfig
    goal: GoalConfig
    sac: object               # SACConfig
    composite: CompositeConfig
    switch: SwitchSearchConfig

    def __post_init__(self):
        if self.switch.candidate_fitness == "rollout" and not self.goal.observe_thresholds:
            raise SkillswitchError("switch.candidate_fitness: rollout needs goal.observe_thresholds: true (a gating "
                                   "network blind to its thresholds would score every candidate alike)")
        if self.train.mirror_fraction:
            raise SkillswitchError("train.mirror_fraction: the goal task is not its own mirror image (its goal and "
                                   "the transverse gallop are not); set it to 0")

    def to_dict(self) -> dict:
        return {"experts": self.experts, "expert_sha256": dict(self.expert_sha256), "train": to_dict(self.train),
                "goal": to_dict(self.goal), "sac": self.sac.to_dict(), "composite": to_dict(self.composite),
                "switch": to_dict(self.switch)}


def multiskill_run_config(experts: str | os.PathLike, path: str | os.PathLike | None = None,
                          steps: int | None = None, seed: int | None = None, executor: str | None = None,
                          ray_address: str | None = None, cma_seed: int | None = None) -> MultiSkillRunConfig:
    """Defaults, then the YAML at `path` (sections train, goal, sac, composite, switch), then the flags
    (`cma_seed`: switch.seed, the CMA-ES search's)."""
    from skillswitch.learn.sac_config import SACConfig

    data = load_run_file(path, SECTIONS, keys=("experts", "expert_sha256"), steps=steps, seed=seed)
    expert_policies = load_experts(experts)
    goal_values = data["goal"]
    clocks = expert_clocks(expert_policies)
    if goal_values.get("clocks", clocks) != clocks:
        raise SkillswitchError("goal.clocks must be the experts' own clocks (from their policy files); remove it from the config")
    switch_values = data["switch"]
    if executor is not None:
        if executor not in EXECUTORS:
            raise SkillswitchError(f"unknown executor {executor!r}; valid executors: {', '.join(EXECUTORS)}")
        switch_values["executor"] = executor
    if ray_address is not None:
        switch_values["ray_address"] = ray_address
    if cma_seed is not None:
        switch_values["seed"] = cma_seed
    switch = build(SwitchSearchConfig, switch_values)
    start = {"x1": switch.x0[0], "x2": switch.x0[1]}
    if any(goal_values.get(k, v) != v for k, v in start.items()):
        raise SkillswitchError("the starting thresholds are switch.x0; remove goal.x1 / goal.x2 from the config")
    features = expert_features(expert_policies)
    for key, value in features.items():
        if tuple(goal_values.get(key, value)) != value:
            raise SkillswitchError(f"goal.{key} comes from the experts' policy files; remove it from the config")
    goal = build(GoalConfig, {**goal_values, **start, "clocks": clocks, **features})
    if switch.bounds[1] > goal.goal_distance_max:
        raise SkillswitchError(f"switch.bounds {list(switch.bounds)} reach beyond goal.goal_distance_max "
                               f"({goal.goal_distance_max:g} m): a switch there would never happen")
    return MultiSkillRunConfig(
        experts=str(experts),
        expert_sha256=expert_hashes(expert_policies),
        train=build(TrainConfig, data["train"]), goal=goal, sac=SACConfig.from_dict(data["sac"]),
        composite=build(CompositeConfig, data["composite"]), switch=switch)


# ---------------------------------------------------------------- the trainee
class MultiSkillTrainee:
    """The `train.Trainee` of the composite's gating network on the goal task."""

    component_names = COMPONENTS
    extra_names = ("distance",)
    name = "multiskill"

    def __init__(self, config: MultiSkillRunConfig, out: str | os.PathLike):
        self.config = config
        self.train, self.sac = config.train, config.sac
        self.out = Path(out)
        self.experts = load_experts(config.experts)
        hashes = expert_hashes(self.experts)
        if hashes != config.expert_sha256:
            changed = sorted(k for k in hashes if hashes[k] != config.expert_sha256.get(k))
            raise SkillswitchError(f"experts {', '.join(changed)} in {config.experts} differ from the run config's")
        self.task = GoalTask(config.goal, num=config.train.num_envs, seed=config.train.seed)
        self.search = SwitchSearch(config.switch, history_path=self.out / HISTORY_FILE)
        self.task.set_thresholds(*self.search.thresholds)
        if config.goal.observe_thresholds:
            # each episode switches where a candidate of the current search would, and its gating
            # network is told where: it learns to follow the thresholds it is given
            self.task.threshold_sampler = self.search.sample_thresholds
            self.extra_names = ("distance", "x1", "x2")
        self.task = training_task(self.task)   # after the sampler: a SensedTask forwards reads, not writes
        self._executor = None
        self.probe_rng = np.random.default_rng([config.train.seed, 2])  # observations the logged expert weights are taken on
        self.expert_inputs = expert_inputs(**config.goal.expert_features)
        self.expert_weights = tuple(self.experts[name].weights for name in EXPERTS)
        self._pack_experts = None   # jitted on first use: `record`
        packed = (2 * len(EXPERTS) * self.task.act_dim,)
        self.extra_names = (*self.extra_names, "actor_inputs", "next_actor_inputs")
        self.extra_shapes = {"actor_inputs": packed, "next_actor_inputs": packed}
        # a checkpoint leaves them out (3x the replay's bytes, written every epoch): recomputed on --resume
        self.derived_names = ("actor_inputs", "next_actor_inputs")
        self.explore_expert = np.full(config.train.num_envs, -1)   # the expert acting alone, -1: the composite
        self.explore_left = np.zeros(config.train.num_envs, dtype=np.int64)
        self.explored_steps = 0

    def config_dict(self) -> dict:
        return self.config.to_dict()

    def saved_config_dict(self, path: Path) -> dict:
        saved = load_yaml(path)
        if saved.get("expert_sha256") != self.config.expert_sha256:
            raise SkillswitchError(f"--resume with other experts than {path} names (their hashes differ)")
        config = multiskill_run_config(saved["experts"], path, executor=self.config.switch.executor,
                                       ray_address=self.config.switch.ray_address).to_dict()
        config["switch"]["workers"] = self.config.switch.workers  # where candidates run may change
        return config

    def init_state(self, key):
        from skillswitch.learn import sac
        from skillswitch.policies.composite import expert_inputs, gating_inputs, make_composite_actor

        g = self.config.goal
        actor = make_composite_actor(self.config.composite.gating_hidden, self.config.composite.weighting,
                                     expert_inputs(**g.expert_features),
                                     gating_inputs(**g.expert_features, observe_thresholds=g.observe_thresholds))
        return sac.init(key, self.task.obs_dim, self.task.act_dim, self.sac, actor=actor, frozen=self.expert_weights)

    def start_from_policy(self, state, source: str):
        """`state` with the gating network of the shipped composite in folder `source` (multiskill.json +
        gating.npz, no learner: critics and temperature stay fresh), or None if `source` is not one."""
        from skillswitch.learn.train import has_checkpoint
        from skillswitch.policies.composite import import_gating
        from skillswitch.policies.multiskill import load_multiskill

        folder = Path(source)
        if not ((folder / "multiskill.json").is_file() and (folder / "gating.npz").is_file()) \
                or (folder / "learner.npz").is_file() or has_checkpoint(folder):
            return None   # not a shipped composite, or a run whose whole learner (critics too) is there
        shipped = load_multiskill(folder)
        if expert_hashes(shipped.experts) != expert_hashes(self.experts):
            raise SkillswitchError(f"train.init_from {source!r}: its composite was trained over other experts")
        actor_params = import_gating(state.actor_params, shipped.gating)
        if actor_params is None:
            raise SkillswitchError(f"train.init_from {source!r}: its gating network has another shape than this "
                                   f"run's (gating_hidden, observed thresholds)")
        return state.replace(actor_params=actor_params)

    def epoch_start(self, env_steps: int) -> None:
        # every epoch starts fresh episodes (`loop.training_epochs`), so no segment outlives one:
        # nothing to checkpoint, and --resume continues exactly
        self.explore_expert[:] = -1
        self.explore_left[:] = 0
        self.explored_steps = 0

    def behaviour(self, obs: np.ndarray, actions: np.ndarray, env_steps: int) -> np.ndarray:
        """The composite's actions, except on robots in an exploration segment, which take
        their segment's expert's own sampled action (`CompositeConfig.expert_exploration`)."""
        c = self.config.composite
        if c.expert_exploration == 0.0:
            return actions
        rng = np.random.default_rng([self.train.seed, 3, env_steps])   # stateless: resumes exactly
        lo, hi = (max(1, int(round(t / DT))) for t in c.exploration_segment_s)
        # a free robot starts a segment with probability q per step; segments last L steps on
        # average, so the long-run explored fraction is qL / (1 + qL) = expert_exploration
        q = c.expert_exploration / ((lo + hi) / 2 * (1.0 - c.expert_exploration))
        start = (self.explore_left == 0) & (rng.uniform(size=len(actions)) < q)
        self.explore_expert[self.explore_left == 0] = -1
        self.explore_expert[start] = rng.integers(len(EXPERTS), size=int(start.sum()))
        self.explore_left[start] = rng.integers(lo, hi + 1, size=int(start.sum()))
        actions = np.array(actions, dtype=np.float32)
        for k, name in enumerate(EXPERTS):
            rows = np.flatnonzero(self.explore_expert == k)
            if len(rows):
                mean, log_std = self.experts[name].gaussian(obs[rows][:, self.expert_inputs[k]])
                actions[rows] = np.tanh(mean + np.exp(log_std) * rng.standard_normal(mean.shape))
        exploring = self.explore_left > 0
        self.explored_steps += int(exploring.sum())
        self.explore_left[exploring] -= 1
        return actions

    def record(self, step: Step):
        distance, s = step.info["distance"], step.state
        sums = {"goal/distance": float(distance.sum()), "goal/within_0.5m": float((distance < 0.5).sum()),
                "goal/fallen": float(self.task.fallen(s).sum()),
                "goal/forward_speed": float(s.lin_vel_heading[:, 0].sum())}
        num = len(distance)
        packed = self.pack_experts(np.concatenate([step.obs, step.next_obs]))
        extras = {"distance": distance, "actor_inputs": packed[:num], "next_actor_inputs": packed[num:]}
        if "x1" in self.extra_names:
            extras.update(x1=self.task.robot_thresholds[:, 0].copy(), x2=self.task.robot_thresholds[:, 1].copy())
        return step.info["components"], extras, sums

    def pack_experts(self, obs: np.ndarray) -> np.ndarray:
        """The experts' `packed_expert_gaussians` on (N, obs_dim) `obs`, jitted on the acting device
        (numpy's fifteen small products cost a step ~5x as much; docs/design.md, "Training
        throughput"), in calls of one shape, a step's 2 x num_envs rows, the last one padded: a
        restored replay's (`derive_extras`) are then the bits recorded (XLA's sums may change with
        the shape), and a resumed run is the uninterrupted one."""
        if self._pack_experts is None:
            import jax
            import jax.numpy as jnp

            device = jax.devices()[-1]   # the acting device (`loop.Learner`): the update runs on the first
            weights = jax.device_put(self.expert_weights, device)
            packed = jax.jit(partial(packed_expert_gaussians, inputs=self.expert_inputs, xp=jnp))
            self._pack_experts = lambda rows: packed(weights, jax.device_put(rows, device))
        rows, n = 2 * self.train.num_envs, len(obs)
        if n == 0:
            return np.zeros((0, *self.extra_shapes["actor_inputs"]), np.float32)
        padded = np.zeros((-(-n // rows) * rows, obs.shape[1]), np.float32)
        padded[:n] = obs
        return np.concatenate([np.asarray(self._pack_experts(padded[i:i + rows]))
                               for i in range(0, len(padded), rows)])[:n]

    def derive_extras(self, columns: dict) -> dict:
        """The experts' Gaussians on a restored replay's observations and next observations."""
        return {"actor_inputs": self.pack_experts(np.asarray(columns["obs"])),
                "next_actor_inputs": self.pack_experts(np.asarray(columns["next_obs"]))}

    def prepare_batches(self, batches: dict) -> dict:
        """Rewards relabelled for the thresholds training uses now, or, for a gating network that
        observes them, for each transition's own (those its observation holds)."""
        x1, x2 = (batches["x1"], batches["x2"]) if "x1" in self.extra_names else (self.task.x1, self.task.x2)
        goal = self.config.goal
        reward = relabel(named_components(batches["reward_components"], COMPONENTS), batches["distance"], x1, x2, goal,
                         goal_bearing(np.asarray(batches["next_obs"])) if goal.needs_bearing else None)
        return {**batches, "reward": reward.astype(np.float32)}

    def epoch_end(self, epoch: int, state, replay, summary: dict) -> dict:
        from skillswitch.learn import sac

        out = {"switch/x1": self.task.x1, "switch/x2": self.task.x2}
        if self.config.switch.schedule == "after_training":
            # a run trained on (--resume with more --steps) makes an earlier search's scores stale
            (self.out / HISTORY_FILE).unlink(missing_ok=True)
        if self.config.composite.expert_exploration:
            out["explore/expert_fraction"] = self.explored_steps / max(1, self.train.epoch_steps)
        probe = replay.sample(self.probe_rng, 2048)["obs"][0]
        weights = np.asarray(sac.actor_intermediates(state, probe)["expert_weights"][0])
        dominant = np.bincount(weights.argmax(axis=1), minlength=len(EXPERTS)) / len(weights)
        for k, name in enumerate(EXPERTS):
            out[f"experts/mean_weight/{name}"] = float(weights[:, k].mean())
            out[f"experts/dominant_fraction/{name}"] = float(dominant[k])
        if self.search.due(epoch):
            record = self.run_generation(state, replay)
            self.task.set_thresholds(record["x1"], record["x2"])
            out.update({"switch/generation": record["generation"], "switch/best_cost": record["best_cost"],
                        "switch/generation_best_cost": record["generation_best_cost"],
                        "switch/generation_mean_cost": record["generation_mean_cost"], "switch/sigma": record["sigma"],
                        "switch/std_x1": record["stds"][0], "switch/std_x2": record["stds"][1],
                        "switch/x1": record["x1"], "switch/x2": record["x2"]})
        return out

    def run_generation(self, state, replay) -> dict:
        """One CMA-ES generation; its candidates share their evaluation episodes and, branching, one draw of
        replay batches (common random numbers)."""
        c = self.config.switch
        if c.candidate_fitness == "rollout":
            fitness = RolloutFitness(state, self.config.goal.task_distribution(), c.fitness)
        else:
            batches = replay.sample(np.random.default_rng(self.search.generation_seed()), self.sac.batch_size,
                                    c.candidate_updates)
            fitness = BranchAndTrainFitness(state, {k: batches[k] for k in ("obs", "action", "next_obs", "terminated",
                                                                            "reward", "reward_components", "distance",
                                                                            "actor_inputs", "next_actor_inputs")},
                                            COMPONENTS, self.config.goal, objective=c.fitness)
        if self._executor is None:  # kept for the run: workers keep their imports and compiled updates
            self._executor = make_executor(c.executor, **c.executor_options())
        return self.search.step(fitness, self._executor)

    def close(self) -> None:
        if self._executor is not None:
            self._executor.close()
            self._executor = None

    def export(self, out: Path, state, env_steps: int, epoch: int) -> None:
        from skillswitch import __version__
        from skillswitch.policies.composite import composition_formula, export_gating, gating_blocks
        from skillswitch.policies.multiskill import save_multiskill
        from skillswitch.tasks.deployment import preset_name

        layout = self.task.layout
        save_multiskill(out, export_gating(state.actor_params), self.experts, {
            "weighting": self.config.composite.weighting, "x1": self.task.x1, "x2": self.task.x2,
            "gating_hidden": list(self.config.composite.gating_hidden),
            "gating_observation_layout": [[name, layout.slice(name).stop - layout.slice(name).start]
                                          for name in gating_blocks(self.config.goal.observe_thresholds)],
            "composition": composition_formula(self.config.composite.weighting),
            "goal_config": to_dict(self.config.goal), "deployment": preset_name(self.config.goal.deployment),
            "cma_generations": self.search.generation,
            "objective": self.config.switch.fitness, "candidate_fitness": self.config.switch.candidate_fitness,
            "env_steps": env_steps, "epoch": epoch, "code_version": __version__})

    def postfix(self, summary: dict) -> dict:
        return {"ret": f"{summary['episode/return']:.1f}", "d": f"{summary['goal/distance']:.1f}",
                "x": f"{self.task.x1:.1f}/{self.task.x2:.1f}"}

    def state_dict(self) -> dict[str, np.ndarray]:
        return self.search.state_dict()

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        if state:
            self.search.load_state_dict(state)
            if self.config.switch.schedule == "during_training":   # after training, the history is the search's own
                self.search.write_history(self.out / HISTORY_FILE)  # drop generations newer than the checkpoint
            self.task.set_thresholds(*self.search.thresholds)


def multiskill_epochs(config: MultiSkillRunConfig, out: str | os.PathLike, resume: bool = False,
                     progress_bar: bool = True, position: int = 0):
    """`train-multiskill` one epoch at a time (`train.training_epochs`), then, with `switch.schedule:
    after_training`, the search on the trained composite; returns the last epoch's summary."""
    if is_run_config(config.train.init_from):
        raise SkillswitchError(f"train.init_from {config.train.init_from!r}: a multi-skill run starts from another "
                               "multi-skill run directory or checkpoint, not from a run config")
    summary = yield from training_epochs(MultiSkillTrainee(config, out), out, resume, progress_bar, position)
    if config.switch.schedule == "after_training":
        search_after_training(out, config.switch, progress_bar)
    return summary


def train_multiskill(config: MultiSkillRunConfig, out: str | os.PathLike, resume: bool = False,
                     progress_bar: bool = True) -> dict:
    """Train the gating network into run directory `out`; returns the last epoch's summary."""
    return run_epochs(multiskill_epochs(config, out, resume, progress_bar))


def search_after_training(run: str | os.PathLike, switch: SwitchSearchConfig, progress_bar: bool = True) -> dict:
    """`switch.schedule: after_training`: CMA-ES on the trained composite in run directory `run`, the
    policy fixed (`learn.switching.search_policy`), resumed from run/cma_history.json; the search's
    last thresholds become the composite's (run/multiskill.json).  Returns the last record."""
    from skillswitch.learn.switching import search_policy
    from skillswitch.policies.multiskill import set_switch_distances

    run = Path(run)
    with make_executor(switch.executor, **switch.executor_options()) as executor:
        search = search_policy(run, switch, run / HISTORY_FILE, executor, progress_bar)
    x1, x2 = search.thresholds
    set_switch_distances(run, x1, x2, cma_generations=search.generation, cma_converged=search.converged())
    return search.history[-1]


__all__ = ["CompositeConfig", "MultiSkillRunConfig", "MultiSkillTrainee", "multiskill_run_config",
           "multiskill_epochs", "search_after_training", "train_multiskill"]
