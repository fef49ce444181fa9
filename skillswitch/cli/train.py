"""`skillswitch train`, `train-multiskill`, `train-estimator`: the three trainers."""
from __future__ import annotations

import argparse
from pathlib import Path

from skillswitch.cli.common import RUNS, add_command, config_option, print_result
from skillswitch.config import recipe
from skillswitch.errors import SkillswitchError


def add_commands(sub) -> None:
    add_recipes(sub)
    add_train(sub)
    add_train_multiskill(sub)
    add_train_estimator(sub)


def add_recipes(sub) -> None:
    """`skillswitch recipes [NAME]`: where the installed recipes are."""
    p = add_command(sub, "recipes", "print where the installed recipes are: the folder, or one recipe's file",
                    "The recipes (run configs) that install with the package: every shipped policy's, the "
                    "composite's and the pipeline's.  With NAME, the path of that recipe, to pass to --config "
                    "or to copy and edit; without it, the folder, then each recipe's name.")
    p.add_argument("name", nargs="?", metavar="NAME", help="a recipe's name, e.g. trot, trot-stage1, multiskill, "
                                                           "pipeline (default: list them all)")
    p.set_defaults(func=_cmd_recipes)


def _cmd_recipes(args: argparse.Namespace) -> int:
    from skillswitch.config import RECIPES

    names = sorted(path.stem for path in RECIPES.glob("*.yaml"))
    if args.name is None:
        print("\n".join((str(RECIPES), *names)))
    elif args.name not in names:
        raise SkillswitchError(f"no recipe {args.name!r}; installed: {', '.join(names)}")
    else:
        print(recipe(args.name))
    return 0


def training_summary(out: str | Path, summary: dict) -> dict:
    """What a trainer prints: its run directory and its last epoch's summary, the per-term rewards left out."""
    return {"out": str(out), **{k: v for k, v in summary.items() if not k.startswith("reward_terms/")}}


def run_config_file(args: argparse.Namespace, out: str | Path, given: str | None = None) -> str | None:
    """The config file given (default: --config), or on --resume without one the run's own saved config.yaml."""
    given = args.config if given is None else given
    if given is None and args.resume and (Path(out) / "config.yaml").is_file():
        return str(Path(out) / "config.yaml")
    return given


def add_run_arguments(parser: argparse.ArgumentParser, default_out: str, resume_note: str = "") -> None:
    """The options every training command shares: budget, run directory, seed, resume, quiet."""
    from skillswitch.learn.train import TrainConfig

    config_option(parser, TrainConfig, "steps", "train.steps", "in a staged recipe, whose train.init_from names a "
                   "first stage's config, every stage's, as --seed does")
    parser.add_argument("--out", help=f"run directory (default: {default_out})")
    config_option(parser, TrainConfig, "seed", "train.seed", "in a staged recipe every stage's")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last complete checkpoint (the previous one if the "
                             "last is unreadable), with its saved config.yaml unless --config is given" + resume_note)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_train(sub) -> None:
    """`skillswitch train` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.sac_config import SACConfig
    from skillswitch.learn.train import TrainConfig
    from skillswitch.tasks.config import TaskConfig

    train = add_command(
        sub, "train", "train one single skill with SAC, or several at once in one process",
        "Train SKILL with SAC. The run directory gets config.yaml, TensorBoard logs (tb/), "
        "metrics.jsonl, atomic checkpoints every epoch (checkpoint/) and the exported policy "
        "(policy.npz + policy.json).",
        "Several skills (e.g. `train recovery trot pace bound gallop --out DIR`) train in one "
        "process, an epoch of each in turn, each into DIR/SKILL with its own config, curves and "
        "checkpoints, from --config-dir/SKILL.yaml (default: the shipped recipes in skillswitch/configs/); "
        "--resume continues every run that has a checkpoint and starts the others.",
        epilog="config file sections and keys:\n train:\n" + describe(TrainConfig)
               + "\n task:\n" + describe(TaskConfig)
               + "\n sac:\n" + describe(SACConfig))
    train.add_argument("skill", nargs="+", help="recovery, trot, pace, bound or gallop; several: one run of each")
    train.add_argument("--config", help="YAML run config with sections train, task, sac (see skillswitch/configs/); one skill only")
    train.add_argument("--config-dir", metavar="DIR", help="several skills: the folder of their run configs, "
                                                           "DIR/SKILL.yaml (default: configs; on --resume each run's "
                                                           "own config.yaml)")
    add_run_arguments(train, str(RUNS / "SKILL-seedS") + "; several skills: " + str(RUNS / "experts-seedS"))
    train.set_defaults(func=_cmd_train)


def _cmd_train(args: argparse.Namespace) -> int:
    from skillswitch.learn.train import run_config, train, train_many

    if len(args.skill) > 1:
        if args.config is not None:
            raise SkillswitchError("--config names one skill's run config; several skills take theirs from "
                                   "--config-dir (DIR/SKILL.yaml)")
        out = Path(args.out or RUNS / f"experts-seed{args.seed or 0}")
        configs = []
        for skill in args.skill:
            given = None if args.config_dir is None else str(Path(args.config_dir) / f"{skill}.yaml")
            path = run_config_file(args, out / skill, given) or str(recipe(skill))
            configs.append(run_config(skill, path, steps=args.steps, seed=args.seed))
        summaries = train_many(configs, out, resume=args.resume, progress_bar=not args.quiet, stage_steps=args.steps)
        return print_result({"out": str(out), "runs": {skill: training_summary(out / skill, summary)
                                                        for skill, summary in summaries.items()}}, True)
    if args.config_dir is not None:
        raise SkillswitchError("--config-dir is for several skills; one skill takes --config FILE")
    skill = args.skill[0]
    out = args.out or str(RUNS / f"{skill}-seed{args.seed or 0}")
    config = run_config(skill, run_config_file(args, out), steps=args.steps, seed=args.seed)
    out = args.out or str(RUNS / f"{skill}-seed{config.train.seed}")
    summary = train(config, out, resume=args.resume, progress_bar=not args.quiet, stage_steps=args.steps)
    return print_result(training_summary(out, summary), True)


def add_train_multiskill(sub) -> None:
    """`skillswitch train-multiskill` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.executors import EXECUTORS
    from skillswitch.learn.multiskill import CompositeConfig
    from skillswitch.learn.sac_config import SACConfig
    from skillswitch.learn.switch_config import SwitchSearchConfig
    from skillswitch.learn.train import TrainConfig
    from skillswitch.tasks.goal import GoalConfig

    multi = add_command(
        sub, "train-multiskill", "train the gating network over five frozen experts, with CMA-ES on the switch distances",
        "SAC on the goal task trains the gating network of the composite policy (MCP over the five frozen experts "
        "in --experts).  With switch.schedule after_training (skillswitch/configs/multiskill.yaml) every training episode "
        "draws its own switch distances, and CMA-ES then searches (x1, x2) once on the trained composite, its "
        "policy fixed, until switch.stop_std or switch.generations (resumable from cma_history.json).  With "
        "during_training (the paper's), every switch.rl_iterations_per_generation epochs one CMA-ES generation scores candidate "
        "switch distances (x1, x2) on switch.fitness (an objective of sweep-thresholds), either by branching the "
        "learner, training it on replay batches relabelled for the candidate and evaluating the branch "
        "(switch.candidate_fitness branch_and_train, the paper's) or, for a gating network that observes its "
        "thresholds, by rolling out the current policy told the candidate's (rollout); training goes on with the "
        "generation's thresholds.",
        "The run directory gets config.yaml (with the experts' hashes), tb/, metrics.jsonl (including the expert "
        "weights and the CMA-ES progress), checkpoint/, cma_history.json and the exported composite "
        "(gating.npz + multiskill.json).",
        epilog="config file sections and keys:\n train:\n" + describe(TrainConfig)
               + "\n goal (x1, x2 start at switch.x0; clocks come from the experts):\n" + describe(GoalConfig)
               + "\n composite:\n" + describe(CompositeConfig)
               + "\n switch:\n" + describe(SwitchSearchConfig)
               + "\n sac:\n" + describe(SACConfig))
    multi.add_argument("--experts", help="folder holding recovery/, trot/, pace/, bound/, gallop/ (e.g. policies); "
                                         "required except on --resume, which reads it from the run's config.yaml")
    multi.add_argument("--config", help="YAML run config with sections train, goal, sac, composite, switch "
                                        "(see skillswitch/configs/multiskill.yaml)")
    add_run_arguments(multi, str(RUNS / "multiskill-seedS"), resume_note=" (the executor may change)")
    config_option(multi, SwitchSearchConfig, "executor", "switch.executor", choices=EXECUTORS)
    config_option(multi, SwitchSearchConfig, "ray_address", "switch.ray_address")
    multi.set_defaults(func=_cmd_train_multiskill)


def _cmd_train_multiskill(args: argparse.Namespace) -> int:
    from skillswitch.learn.multiskill import multiskill_run_config, train_multiskill

    out = args.out or str(RUNS / f"multiskill-seed{args.seed or 0}")
    config_file = run_config_file(args, out)
    experts = args.experts
    if experts is None:
        if not args.resume:
            raise SkillswitchError("--experts is required (it may be left out only on --resume, where the run's "
                                   "config.yaml names them)")
        if config_file is None:
            raise SkillswitchError(f"nothing to resume: {Path(out) / 'config.yaml'} does not exist")
        from skillswitch.config import load_yaml

        experts = load_yaml(config_file).get("experts")
        if not isinstance(experts, str):
            raise SkillswitchError(f"{config_file} names no experts; pass --experts")
    config = multiskill_run_config(experts, config_file, steps=args.steps, seed=args.seed,
                                   executor=args.executor, ray_address=args.ray_address)
    out = args.out or str(RUNS / f"multiskill-seed{config.train.seed}")
    summary = train_multiskill(config, out, resume=args.resume, progress_bar=not args.quiet)
    return print_result(training_summary(out, summary), True)


def add_train_estimator(sub) -> None:
    """`skillswitch train-estimator` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.estimator import EstimatorConfig
    from skillswitch.tasks.sensors import SensorConfig

    est = add_command(
        sub, "train-estimator", "collect (measured history, true velocity) pairs with the shipped policies and train "
        "the velocity estimator",
        "Runs every expert in POLICIES/<skill> in its own task and the composite in POLICIES/multiskill in goal "
        "episodes (fallen starts, pushes, friction drawn per episode), observed through the sensor model, and "
        "fits an MLP from the measured history (gravity, angular velocity and joint positions now and two steps "
        "before, joint velocities: 66 values) to the trunk's linear velocity in the heading frame.",
        "The run directory gets config.yaml, pairs/ (each source's pairs), tb/, metrics.jsonl, checkpoint/ (every "
        "epoch) and the estimator (estimator.npz + estimator.json); `skillswitch ship estimator --run DIR` ships it.",
        epilog="config file sections and keys:\n train:\n" + describe(EstimatorConfig)
               + "\n sensors (default: the 'default' noise of eval --sensor-noise):\n" + describe(SensorConfig))
    est.add_argument("--policies", help="folder holding the five experts and multiskill/ (e.g. policies); required "
                                        "except on --resume")
    est.add_argument("--config", help="YAML run config with sections train, sensors")
    config_option(est, EstimatorConfig, "pairs", "train.pairs")
    est.add_argument("--out", help=f"run directory (default: {RUNS / 'estimator'})")
    config_option(est, EstimatorConfig, "seed", "train.seed")
    est.add_argument("--resume", action="store_true", help="continue the run in --out: sources already collected are "
                                                            "kept, training goes on from the last epoch")
    est.add_argument("--quiet", action="store_true", help="no progress bar")
    est.set_defaults(func=_cmd_train_estimator)


def _cmd_train_estimator(args: argparse.Namespace) -> int:
    from skillswitch.learn.estimator import estimator_run_config, train_estimator

    out = args.out or str(RUNS / "estimator")
    config_file = run_config_file(args, out)
    policies = args.policies
    if policies is None:
        from skillswitch.config import load_yaml

        saved = load_yaml(config_file).get("policies") if args.resume and config_file else None
        if not isinstance(saved, str):
            raise SkillswitchError("--policies is required (it may be left out only on --resume, where the run's "
                                   "config.yaml names them)")
        policies = saved
    config = estimator_run_config(policies, config_file, pairs=args.pairs, seed=args.seed)
    summary = train_estimator(config, out, resume=args.resume, progress_bar=not args.quiet)
    return print_result({"out": str(out), **summary}, True)
