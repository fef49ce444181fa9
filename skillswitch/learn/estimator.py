"""`skillswitch train-estimator`: the velocity estimator's pairs and its training.

Pairs (measured history, true `lin_vel_heading`) come from running every shipped
expert in its own task and the composite in goal episodes (fallen starts, so
falls and recoveries), all with random pushes and a floor friction drawn per
episode, through the sensor model (`tasks.sensors`); `robots` robots per source
step together.  The last `validation_robots` robots of each source are held out:
their episodes are the validation set, per gait.  Then an MLP (2 x 256 ReLU) is
fitted by MSE on normalised inputs and outputs with AdamW (JAX/optax).

A run directory holds:
  config.yaml          the resolved run config (train, sensors)
  pairs/SOURCE.npz     each source's pairs, written when that source is collected
  tb/, metrics.jsonl   training loss and validation RMSE per epoch
  checkpoint/          the parameters and optimizer state after each epoch (`learn.run_checkpoints`)
  estimator.npz, .json the estimator (`policies.estimator`), rewritten every epoch

`--resume` skips the sources already collected and continues from the last epoch.
"""
from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from skillswitch.config import (PUSH_FORCE_MAX_N, build, field, integer, load_run_file, load_yaml, number_in, positive,
                                to_dict, validate)
from skillswitch.errors import SkillswitchError
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic
from skillswitch.tasks.goal import EXPERTS
from skillswitch.tasks.layout import ESTIMATOR_LAYOUT
from skillswitch.tasks.sensors import DEFAULT_NOISE, SensedTask, SensorConfig

SOURCES = EXPERTS + ("multiskill",)


def _friction_range(x) -> bool:
    return isinstance(x, tuple) and len(x) == 2 and all(positive(v) for v in x) and x[0] <= x[1]


@dataclass(frozen=True)
class EstimatorConfig:
    # the paper: 215,000 pairs collected with the learned policies
    pairs: int = field(215_000, "training + validation pairs in all, shared equally by the sources (the five experts "
                                "and the composite)", integer(len(SOURCES)), f"integer >= {len(SOURCES)}")
    robots: int = field(16, "robots per source stepped together", integer(2), "integer >= 2")
    validation_robots: int = field(2, "of those, robots whose episodes are held out for validation", integer(1),
                                   "integer >= 1")
    push_force: float = field(50.0, "random pushes on the trunk while collecting, N (0.1 s every ~2 s)",
                              number_in(0.0, PUSH_FORCE_MAX_N), f"a number in [0, {PUSH_FORCE_MAX_N:g}]")
    friction_range: tuple[float, float] = field((0.5, 1.0), "floor friction drawn per episode from [lo, hi]",
                                                _friction_range, "two numbers 0 < lo <= hi")
    hidden: tuple[int, ...] = field((256, 256), "hidden layer widths (ReLU)",
                                    lambda x: isinstance(x, tuple) and len(x) >= 1 and all(integer(1)(v) for v in x),
                                    "one or more integers >= 1")
    epochs: int = field(60, "passes over the training pairs", integer(1), "integer >= 1")
    batch_size: int = field(1024, "pairs per gradient step", integer(1), "integer >= 1")
    lr: float = field(1e-3, "AdamW learning rate", positive, "> 0")
    weight_decay: float = field(5e-4, "AdamW weight decay", number_in(0.0, 1.0), "in [0, 1]")
    seed: int = field(0, "seed of the episodes, the initial weights and the batches", integer(0), "integer >= 0")

    def __post_init__(self):
        validate(self)
        if self.validation_robots >= self.robots:
            raise SkillswitchError(f"EstimatorConfig.validation_robots = {self.validation_robots} leaves no training "
                                   f"robots of {self.robots}")


@dataclass(frozen=True)
class EstimatorRunConfig:
    policies: str
    train: EstimatorConfig
    sensors: SensorConfig

    def to_dict(self) -> dict:
        return {"policies": self.policies, "train": to_dict(self.train), "sensors": to_dict(self.sensors)}


def estimator_run_config(policies: str, path: str | os.PathLike | None = None, pairs: int | None = None,
                         seed: int | None = None) -> EstimatorRunConfig:
    """Defaults (the sensors: `tasks.sensors.DEFAULT_NOISE`), then the YAML file at `path`, then `pairs`/`seed`."""
    data = load_run_file(path, ("train", "sensors"), keys=("policies",), seed=seed)
    if pairs is not None:
        data["train"]["pairs"] = pairs
    return EstimatorRunConfig(policies=str(policies), train=build(EstimatorConfig, data["train"]),
                              sensors=build(SensorConfig, data["sensors"], base=DEFAULT_NOISE))


# ---------------------------------------------------------------- collection
def _source_policy(policies: Path, name: str):
    """(policy, its task, provenance) of source `name`: an expert in its own task, or the composite in goal episodes."""
    from skillswitch.policies.saved import policy_files_sha256

    if name == "multiskill":
        from skillswitch.policies.multiskill import load_multiskill, trained_goal_config
        from skillswitch.tasks.goal import GoalTask

        policy = load_multiskill(policies / name)
        files = ("gating.npz", "multiskill.json")
        sha = {f: hashlib.sha256((policies / name / f).read_bytes()).hexdigest() for f in files}
        return policy, lambda push, seed, n: GoalTask(trained_goal_config(policy, push_force=push), n, seed), sha
    from skillswitch.policies.saved import check_compatible, load_policy, trained_task_config
    from skillswitch.tasks.skills import SkillTask

    policy = load_policy(policies / name)
    check_compatible(policy, name)

    def task(push, seed, n):
        return SkillTask(trained_task_config(policy, friction_range=None, payload_range=None, push_force=push), n, seed)
    return policy, task, policy_files_sha256(policies / name)


def collect_source(policy, make_task, pairs: int, config: EstimatorConfig, sensors: SensorConfig, seed: int,
                   progress=None) -> dict[str, np.ndarray]:
    """`pairs` (or a few more) pairs of `policy` acting deterministically in `make_task(push, seed, robots)`,
    observed through `sensors`, robots autoreset: x (P, 66) float32, y (P, 3) float32 (the true
    lin_vel_heading of the snapshot x's newest readings are of), validation (P,) bool."""
    from skillswitch.tasks.runner import run

    task = SensedTask(make_task(config.push_force, seed, config.robots), sensors, seed=seed + 1)
    rng = np.random.default_rng([seed, 2])
    held_out = np.arange(config.robots) >= config.robots - config.validation_robots
    xs, ys = [], []

    def new_floors(t, _):
        started = np.flatnonzero(t.steps == 0)
        if started.size:
            t.sim.set_friction(started, rng.uniform(*config.friction_range, size=started.size))

    def record(step) -> None:
        xs.append(task.estimator_input())
        ys.append(task.history[0].lin_vel_heading.astype(np.float32))
        if progress is not None:
            progress.update(config.robots)

    run(task, lambda obs, t: policy.act(obs), -(-pairs // config.robots), obs=task.reset(), on_step=record,
        before_step=new_floors, autoreset=True)
    return {"x": np.concatenate(xs), "y": np.concatenate(ys), "validation": np.tile(held_out, len(xs))}


# ---------------------------------------------------------------- the network
def init_params(key, sizes: tuple[int, ...]) -> dict:
    """He-uniform weights, zero biases, as `w0, b0, ...` (what `policies.gaussian.mlp_forward` reads)."""
    import jax
    import jax.numpy as jnp

    params = {}
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        key, sub = jax.random.split(key)
        limit = np.sqrt(6.0 / n_in)
        params[f"w{i}"] = jax.random.uniform(sub, (n_in, n_out), jnp.float32, -limit, limit)
        params[f"b{i}"] = jnp.zeros(n_out, jnp.float32)
    return params


def save_estimator_state(path, state) -> None:
    """Write the estimator's training state (parameters and optimizer state), one array per leaf."""
    import jax

    save_npz_atomic(path, {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(jax.tree.leaves(state))})


def load_estimator_state(path, template):
    """Read what `save_estimator_state` wrote, in the structure of `template`."""
    import jax

    data = load_npz(path)
    leaves, treedef = jax.tree.flatten(template)
    saved = [data.get(f"leaf_{i:04d}") for i in range(len(leaves))]
    if len(data) != len(leaves) or any(s is None or s.shape != np.shape(leaf) for s, leaf in zip(saved, leaves)):
        raise SkillswitchError(f"{path} is not a checkpoint of this estimator (other network sizes?)")
    return jax.tree.unflatten(treedef, [np.asarray(s, dtype=np.asarray(leaf).dtype) for s, leaf in zip(saved, leaves)])


def _normalisation(x: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
    return {"input_mean": x.mean(axis=0), "input_std": np.maximum(x.std(axis=0), 1e-3),
            "output_mean": y.mean(axis=0), "output_std": np.maximum(y.std(axis=0), 1e-3)}


def rmse(pred: np.ndarray, truth: np.ndarray) -> list[float]:
    """Per-component root mean square error of (P, 3) arrays."""
    return np.sqrt(np.mean((np.asarray(pred, float) - truth) ** 2, axis=0)).tolist()


# ---------------------------------------------------------------- the run
def _check_run_directory(config: EstimatorRunConfig, out: Path, resume: bool) -> None:
    """A fresh run needs an --out without a run; a resumed one its own config.yaml, unchanged."""
    config_path = out / "config.yaml"
    if resume:
        if not config_path.is_file():
            raise SkillswitchError(f"nothing to resume: {config_path} does not exist")
        saved = estimator_run_config(str(load_yaml(config_path).get("policies")), config_path).to_dict()
        if saved != config.to_dict():
            raise SkillswitchError(f"--resume with settings that differ from {config_path}")
    elif config_path.exists():
        raise SkillswitchError(f"{out} already holds an estimator run; pass --resume to continue it or choose another --out")


def _collect_pairs(config: EstimatorRunConfig, out: Path, sources: dict, progress_bar: bool) -> tuple[dict, dict]:
    """Each source's pairs (read back if an earlier run collected them) and their provenance."""
    from tqdm import tqdm

    tc, policies = config.train, Path(config.policies)
    per_source = -(-tc.pairs // len(SOURCES))
    data, provenance = {}, {}
    bar = tqdm(total=per_source * len(SOURCES), unit="pair", disable=not progress_bar, dynamic_ncols=True,
               desc="collect pairs")
    for k, (name, (policy, make_task, sha)) in enumerate(sources.items()):
        path, seed = out / "pairs" / f"{name}.npz", tc.seed * 1000 + k
        if path.is_file():
            data[name] = load_npz(path)
            bar.update(per_source)
        else:
            data[name] = collect_source(policy, make_task, per_source, tc, config.sensors, seed, progress=bar)
            save_npz_atomic(path, data[name])
        provenance[name] = {"path": str(policies / name), "sha256": sha,   # as given to --policies
                            "seed": seed, "pairs": int(len(data[name]["x"]))}
    bar.close()
    return data, provenance


def _epoch_function(optimizer, zx, zy, batch: int):
    """A jitted epoch: `(state, order) -> (state, mean loss)`, one AdamW step per batch of `order`."""
    import jax
    import jax.numpy as jnp
    import optax

    from skillswitch.policies.gaussian import mlp_forward

    n_batches = len(zx) // batch

    @jax.jit
    def epoch_fn(state, order):
        def one(state, idx):
            def loss_fn(p):
                return jnp.mean((mlp_forward(p, zx[idx], jnp) - zy[idx]) ** 2)
            loss, grads = jax.value_and_grad(loss_fn)(state["params"])
            updates, opt = optimizer.update(grads, state["opt"], state["params"])
            return {"params": optax.apply_updates(state["params"], updates), "opt": opt}, loss
        state, losses = jax.lax.scan(one, state, order.reshape(n_batches, batch))
        return state, losses.mean()
    return epoch_fn


def _estimator_metadata(config: EstimatorRunConfig, norm: dict, val_rmse: dict, data: dict, provenance: dict,
                        training_pairs: int, validation_pairs: int, epoch: int) -> dict:
    """estimator.json's content."""
    from skillswitch import __version__
    from skillswitch.policies.estimator import OUTPUT_LAYOUT

    return {
        "input_layout": ESTIMATOR_LAYOUT.to_list(), "output_layout": OUTPUT_LAYOUT,
        "output_frame": "heading frame (the trunk's yaw only), m/s, as the policies observe it",
        "activation": "relu", "hidden": list(config.train.hidden),
        "formula": "v = mlp((x - input_mean) / input_std) * output_std + output_mean",
        "normalisation": {k: v.tolist() for k, v in norm.items()},
        "validation_rmse": val_rmse,
        "data": {"policies": provenance, "pairs": int(sum(len(d["x"]) for d in data.values())),
                 "training_pairs": training_pairs, "validation_pairs": validation_pairs,
                 "sensors": to_dict(config.sensors), "collection": to_dict(config.train)},
        "epoch": epoch, "code_version": __version__,
    }


def train_estimator(config: EstimatorRunConfig, out: str | os.PathLike, resume: bool = False,
                    progress_bar: bool = True) -> dict:
    """Collect the pairs (each source once), train the estimator into `out`; returns the last epoch's summary."""
    import jax
    import jax.numpy as jnp
    import optax

    from skillswitch.learn.run_checkpoints import has_checkpoint, read_checkpoint, write_checkpoint
    from skillswitch.learn.run_log import RunLog
    from skillswitch.policies.estimator import VelocityEstimator, save_estimator

    out, tc = Path(out), config.train
    _check_run_directory(config, out, resume)
    sources = {name: _source_policy(Path(config.policies), name) for name in SOURCES}   # fails before anything is written
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", yaml.safe_dump(config.to_dict(), sort_keys=False))
    t0 = time.perf_counter()
    data, provenance = _collect_pairs(config, out, sources, progress_bar)
    collect_s = time.perf_counter() - t0
    train_x = np.concatenate([d["x"][~d["validation"]] for d in data.values()])
    train_y = np.concatenate([d["y"][~d["validation"]] for d in data.values()])
    val = {n: (d["x"][d["validation"]], d["y"][d["validation"]]) for n, d in data.items()}
    norm = _normalisation(train_x, train_y)
    zx = jnp.asarray((train_x - norm["input_mean"]) / norm["input_std"], jnp.float32)
    zy = jnp.asarray((train_y - norm["output_mean"]) / norm["output_std"], jnp.float32)

    optimizer = optax.adamw(tc.lr, weight_decay=tc.weight_decay)
    params = init_params(jax.random.PRNGKey(tc.seed), (ESTIMATOR_LAYOUT.dim, *tc.hidden, 3))
    state = {"params": params, "opt": optimizer.init(params)}
    batch = min(tc.batch_size, len(zx))
    epoch_fn = _epoch_function(optimizer, zx, zy, batch)
    rng = np.random.default_rng([tc.seed, 3])
    epoch, wall_before = 0, 0.0
    if resume and has_checkpoint(out):
        state, progress, _ = read_checkpoint(out, state, load_estimator_state)
        epoch, wall_before = progress["epoch"], progress["wall_s"]
        rng.bit_generator.state = progress["rng"]
    log = RunLog(out, "epoch", epoch, resume, total=tc.epochs, unit="epoch", desc="train estimator",
                 progress_bar=progress_bar)
    summary: dict = {}
    t_start = time.perf_counter()
    while epoch < tc.epochs:
        order = jnp.asarray(rng.permutation(len(zx))[:len(zx) // batch * batch])
        state, loss = epoch_fn(state, order)
        epoch += 1
        weights = {k: np.asarray(v) for k, v in state["params"].items()}
        val_rmse = {n: rmse(VelocityEstimator(weights, {"normalisation": norm})(x), y) for n, (x, y) in val.items()}
        summary = {"train/loss": float(loss),
                   **{f"val_rmse/{n}/{axis}": r[i] for n, r in val_rmse.items() for i, axis in enumerate("xyz")}}
        wall = wall_before + time.perf_counter() - t_start
        log.write(epoch, {"wall_s": wall}, summary)
        log.bar.update(1)
        log.bar.set_postfix({"loss": f"{float(loss):.4f}", "val_vx": f"{np.mean([r[0] for r in val_rmse.values()]):.3f}"})
        save_estimator(out, weights, _estimator_metadata(config, norm, val_rmse, data, provenance, len(zx),
                                                         sum(len(v[0]) for v in val.values()), epoch))
        write_checkpoint(out, epoch, state, save_estimator_state,
                         {"epoch": epoch, "wall_s": wall, "rng": rng.bit_generator.state, "summary": summary})
    log.close()
    return {**summary, "collect_s": collect_s, "train_s": time.perf_counter() - t_start}
