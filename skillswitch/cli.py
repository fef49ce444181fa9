"""`skillswitch ...`: the command line.

Each subcommand lives in the module that owns it; this file only wires them.
Errors a user can cause (bad names, keys, values, files) are `SkillswitchError`
and print as one line.
"""
from __future__ import annotations

import argparse
import math
import sys
from functools import partial
from pathlib import Path

from skillswitch import jsonio
from skillswitch.config import recipe
from skillswitch.errors import SkillswitchError

RUNS = Path("runs")   # where runs go by default (git-ignored)


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line (the usage itself is one `--help` away)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _integer(minimum: int):
    """argparse type: an integer of at least `minimum`."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        return value
    return parse


def _number(lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False):
    """argparse type: a finite number in [lo, hi] ((lo, hi] if `lo_open`)."""
    valid = f"a finite number {'>' if lo_open else '>='} {lo:g}" if hi == math.inf else \
        f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    if lo == -math.inf and hi == math.inf:
        valid = "a finite number"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {valid}, got {text!r}") from None
        if not (math.isfinite(value) and (lo < value if lo_open else lo <= value) and value <= hi):
            raise argparse.ArgumentTypeError(f"must be {valid}, got {text}")
        return value
    return parse


def _config_option(parser: argparse.ArgumentParser, cls: type, name: str, override: str = "", note: str = "",
                   flag: str = "", **kwargs) -> None:
    """--NAME (or `flag`) from config field `cls.name`: its help text, and its value parsed to the
    field's type and checked by the field's own check (`valid` in the error).  `override` names
    the config key the option overrides (e.g. "train.steps"); `note` adds to the help."""
    import dataclasses

    spec = {f.name: f for f in dataclasses.fields(cls)}[name]
    meta, kind = spec.metadata, {"int": int, "float": float, "str": str}[spec.type]
    check = meta["check"]

    def parse(text: str):
        try:
            value = kind(text)
            ok = check is None or bool(check(value))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise argparse.ArgumentTypeError(f"must be {meta['valid'] or kind.__name__}, got {text}")
        return value

    help_text = meta["help"] + (f" (overrides {override})" if override else "") + (f"; {note}" if note else "")
    if "default" in kwargs and kwargs["default"] is not None:
        help_text += f" (default: {kwargs['default']})"
    parser.add_argument(flag or "--" + name.replace("_", "-"), type=parse, help=help_text, **kwargs)


def _objective_option(parser: argparse.ArgumentParser) -> None:
    """--objective NAME: one of `tasks.objectives`, by default the one the composite was searched for."""
    from skillswitch.tasks.objectives import OBJECTIVES

    parser.add_argument("--objective", choices=tuple(OBJECTIVES), metavar="NAME",
                        help="what each episode scores (default: the objective the policy's multiskill.json names, "
                             "else r_g): " + ", ".join(OBJECTIVES))


def _paragraphs(*texts: str) -> str:
    """Help text paragraphs wrapped to the terminal-friendly width (for RawDescriptionHelpFormatter epilogs)."""
    import textwrap

    return "\n".join(textwrap.fill(t, 100, subsequent_indent="  ") for t in texts)


def _print_result(result: dict, as_json: bool) -> int:
    if as_json:
        print(jsonio.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>24}: {value}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from skillswitch.robot.facts import model_facts

    return _print_result(model_facts(), args.json)


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        from skillswitch.bench.env import bench_env

        result = bench_env(task=args.task, seconds=args.seconds, repeats=args.repeats)
    else:
        from skillswitch.bench.learner import bench_learner

        result = bench_learner(seconds=args.seconds, repeats=args.repeats)
    return _print_result(result, args.json)


def _run_config_file(args: argparse.Namespace, out: str | Path, given: str | None = None) -> str | None:
    """The config file given (default: --config), or on --resume without one the run's own saved config.yaml."""
    given = args.config if given is None else given
    if given is None and args.resume and (Path(out) / "config.yaml").is_file():
        return str(Path(out) / "config.yaml")
    return given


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
            path = _run_config_file(args, out / skill, given) or str(recipe(skill))
            configs.append(run_config(skill, path, steps=args.steps, seed=args.seed))
        summaries = train_many(configs, out, resume=args.resume, progress_bar=not args.quiet, stage_steps=args.steps)
        print(jsonio.dumps({"out": str(out), "runs": {
            skill: {k: v for k, v in summary.items() if not k.startswith("reward_terms/")}
            for skill, summary in summaries.items()}}))
        return 0
    if args.config_dir is not None:
        raise SkillswitchError("--config-dir is for several skills; one skill takes --config FILE")
    skill = args.skill[0]
    out = args.out or str(RUNS / f"{skill}-seed{args.seed or 0}")
    config = run_config(skill, _run_config_file(args, out), steps=args.steps, seed=args.seed)
    out = args.out or str(RUNS / f"{skill}-seed{config.train.seed}")
    summary = train(config, out, resume=args.resume, progress_bar=not args.quiet, stage_steps=args.steps)
    print(jsonio.dumps({"out": str(out), **{k: v for k, v in summary.items() if not k.startswith("reward_terms/")}}))
    return 0


def _cmd_train_multiskill(args: argparse.Namespace) -> int:
    from skillswitch.learn.multiskill import multiskill_run_config, train_multiskill

    out = args.out or str(RUNS / f"multiskill-seed{args.seed or 0}")
    config_file = _run_config_file(args, out)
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
    print(jsonio.dumps({"out": str(out), **{k: v for k, v in summary.items() if not k.startswith("reward_terms/")}}))
    return 0


def _cmd_train_estimator(args: argparse.Namespace) -> int:
    from skillswitch.learn.estimator import estimator_run_config, train_estimator

    out = args.out or str(RUNS / "estimator")
    config_file = _run_config_file(args, out)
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
    print(jsonio.dumps({"out": str(out), **summary}))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from skillswitch.policies.onnx_export import export

    print(export(args.policy, args.format, args.out))
    return 0


# which eval options mean something for which kind of policy
_EVAL_ONLY = {"x1": ("multiskill", "switching"), "x2": ("multiskill", "switching"), "bands": ("switching",),
              "turn_gain": ("switching",), "yaw_rate": ("single",), "velocity": ("single", "multiskill", "switching"),
              "estimator": ("single", "multiskill", "switching"), "experts": ("estimator",), "figure": ("estimator",)}


def _sensing(args: argparse.Namespace):
    """The evaluation's `wrap` from --sensor-noise, --velocity and --estimator (None: today's exact observations)."""
    from skillswitch.tasks.sensors import sensing, sensor_config

    if args.estimator is not None and args.velocity != "estimated":
        raise SkillswitchError("--estimator applies with --velocity estimated only")
    estimator = None
    if args.velocity == "estimated":
        from skillswitch.policies.estimator import load_estimator

        policy = Path(args.policy)
        folder = policy if args.skill == "switching" else (policy if policy.is_dir() else policy.parent).parent
        estimator = load_estimator(args.estimator or folder / "estimator")
    return sensing(sensor_config(args.sensor_noise or "none"), estimator, args.seed)


def _sensing_result(args: argparse.Namespace) -> dict:
    """What the result says of how the policy observed (nothing for the exact state: the output is today's)."""
    if args.sensor_noise in (None, "none") and args.velocity in (None, "true"):
        return {}
    return {"sensor_noise": args.sensor_noise or "none", "velocity": args.velocity or "true"}


def _cmd_eval(args: argparse.Namespace) -> int:
    kind = args.skill if args.skill in ("multiskill", "switching", "estimator") else "single"
    for option, kinds in _EVAL_ONLY.items():
        if getattr(args, option) is not None and kind not in kinds:
            flag = "--" + option.replace("_", "-")
            where = " and ".join("single skills" if k == "single" else f"eval {k}" for k in kinds)
            raise SkillswitchError(f"{flag} applies to {where} only, not to eval {args.skill}")
    if kind == "estimator":
        return _eval_estimator(args)
    if kind != "single":
        return _eval_multiskill(args)
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import load_policy
    from skillswitch.tasks.config import TASK_NAMES

    if args.skill not in TASK_NAMES:
        raise SkillswitchError(f"unknown skill {args.skill!r}; valid: {', '.join(TASK_NAMES)}, multiskill, switching, estimator")
    policy = load_policy(args.policy)
    config = evaluation_config(policy, args.skill, friction=args.friction, push=args.push, yaw_rate=args.yaw_rate or 0.0)
    result = evaluate(config, policy.act, episodes=args.episodes, seed=args.seed, wrap=_sensing(args))
    return _print_result({**result, **_sensing_result(args), "policy": str(args.policy)}, args.json)


def _eval_estimator(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.estimator import estimator_figure, evaluate_estimator
    from skillswitch.policies.estimator import load_estimator
    from skillswitch.tasks.sensors import sensor_config

    if args.push or args.friction != 1.0:
        raise SkillswitchError("--push and --friction do not apply to eval estimator")
    estimator = load_estimator(args.policy)
    sensors = sensor_config(args.sensor_noise or estimator.metadata["data"]["sensors"])
    experts = args.experts or str(Path(args.policy).parent)
    result = evaluate_estimator(estimator, experts, episodes=args.episodes, seed=args.seed, sensors=sensors)
    result["sensor_noise"] = args.sensor_noise or "the estimator's training sensors"
    if args.figure:
        result["figure"] = str(estimator_figure(estimator, experts, args.figure, sensors))
    if args.json:
        return _print_result(result, True)
    print(f"{'gait':>10}  {'rmse vx vy vz':>20}  {'odometry rmse':>20}  {'max |error|':>20}")
    for gait, g in result["gaits"].items():
        print(f"{gait:>10}  " + "  ".join(" ".join(f"{v:6.3f}" for v in g[k]) for k in ("rmse", "odometry_rmse",
                                                                                       "max_abs_error")))
    return 0


def _eval_multiskill(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.multiskill import evaluate_multiskill, format_bands
    from skillswitch.evaluate.transitions import format_transitions
    from skillswitch.policies.multiskill import load_multiskill, switching_policy
    from skillswitch.tasks.goal import SWITCH_PATTERNS

    if args.skill == "switching":
        bands = args.bands or ",".join(SWITCH_PATTERNS)
        policy = switching_policy(args.policy, tuple(bands.split(",")), args.x1, args.x2, args.turn_gain)
    else:
        policy = load_multiskill(args.policy)
    moved = (None, None) if args.skill == "switching" else (args.x1, args.x2)   # the baseline's are in its metadata
    result = evaluate_multiskill(policy, episodes=args.episodes, seed=args.seed, push=args.push, friction=args.friction,
                                 thresholds=moved, wrap=_sensing(args))
    result = {**result, **_sensing_result(args), "policy": str(args.policy)}
    if args.skill == "switching":
        from skillswitch.tasks.goal import BANDS

        result["band_experts"] = dict(zip(BANDS, policy.bands))
    if args.json:
        return _print_result(result, True)
    _print_result({k: v for k, v in result.items() if k not in ("bands", "transitions")}, False)
    print(format_bands(result["bands"]))
    print(format_transitions(result["transitions"]))
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.play import play, read_script
    from skillswitch.evaluate.rollout import DT
    from skillswitch.policies.multiskill import load_multiskill
    from skillswitch.tasks.envs import has_display

    viewer = args.record is None
    if viewer and not has_display():
        raise SkillswitchError("play opens the MuJoCo viewer and needs a display (DISPLAY is not set); headless, "
                               "use --record FILE.mp4 --script FILE")
    if not viewer and args.script is None and args.seconds is None:
        raise SkillswitchError("--record needs --script FILE (the key presses to film) or --seconds S")
    policy = load_multiskill(args.policy)
    script = read_script(args.script) if args.script else []
    if viewer:
        print("arrow keys: up / down move the goal 1 m further / nearer (the gait follows the distance band), "
              "left / right turn it 30 deg; close the window to stop")
    log = play(policy, script, seconds=args.seconds, record=args.record, size=args.size, viewer=viewer,
               progress_bar=not args.quiet)
    leaders = {name: log.leader.count(name) / max(len(log.leader), 1) for name in dict.fromkeys(log.leader)}
    return _print_result({"seconds": len(log.leader) * DT, "record": args.record, "leading_fraction": leaders,
                          "mean_forward_speed": float(sum(log.forward_speed) / max(len(log.forward_speed), 1))}, True)


def _size(text: str) -> tuple[int, int]:
    """argparse type: WIDTHxHEIGHT in pixels, each 16 to 1920."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}") from None
    if not (16 <= width <= 1920 and 16 <= height <= 1920):
        raise argparse.ArgumentTypeError(f"width and height must lie in [16, 1920], got {text}")
    return width, height


# options of `report all` only, and of `report SKILL` only
_REPORT_ALL_ONLY = ("policies", "quick", "seed", "expert_episodes", "quiet")
_REPORT_SKILL_ONLY = ("run", "force", "video_seconds")


def _cmd_report(args: argparse.Namespace) -> int:
    foreign = _REPORT_SKILL_ONLY if args.skill == "all" else _REPORT_ALL_ONLY
    given = [o for o in foreign if getattr(args, o) not in (None, False)]
    if given:
        flag = "--" + given[0].replace("_", "-")
        raise SkillswitchError(f"{flag} applies to report {'SKILL' if args.skill == 'all' else 'all'} only, "
                               f"not to report {args.skill}")
    if args.skill == "all":
        return _report_all(args)
    if args.run is None:
        raise SkillswitchError(f"report {args.skill} needs --run DIR (the run to ship)")
    out = args.out or f"policies/{args.skill}"
    if args.skill == "multiskill":
        from skillswitch.evaluate.multiskill import multiskill_report

        result = multiskill_report(args.run, out, episodes=args.episodes or 20, force=args.force,
                                   **({} if args.video_seconds is None else {"showcase_s": args.video_seconds}))
    else:
        from skillswitch.evaluate.report import skill_report
        from skillswitch.tasks.config import TASK_NAMES

        if args.skill not in TASK_NAMES:
            raise SkillswitchError(f"unknown skill {args.skill!r}; valid: {', '.join(TASK_NAMES)}, multiskill, all")
        result = skill_report(args.skill, args.run, out, episodes=args.episodes or 20, force=args.force,
                              **({} if args.video_seconds is None else {"video_s": args.video_seconds}))
    return _print_result(result, True)


def _report_all(args: argparse.Namespace) -> int:
    import dataclasses

    from skillswitch.evaluate.report_page import QUICK, ReportSettings, build_report

    settings = QUICK if args.quick else ReportSettings()
    overrides = {k: v for k, v in (("episodes", args.episodes), ("seed", args.seed),
                                   ("expert_episodes", args.expert_episodes)) if v is not None}
    result = build_report(args.policies or "policies", args.out or "report", dataclasses.replace(settings, **overrides),
                          progress_bar=not args.quiet)
    return _print_result(result, True)


def _cmd_sweep_thresholds(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.sweep import grid_pairs, parse_axis, parse_pairs, sweep_thresholds, write_landscape
    from skillswitch.learn.executors import executor_options, make_executor

    if args.pairs is not None:
        if args.x1 is not None or args.x2 is not None:
            raise SkillswitchError("--pairs replaces the grid: give either --pairs or --x1 and --x2")
        pairs = parse_pairs(args.pairs)
    elif args.x1 is None or args.x2 is None:
        raise SkillswitchError("give the grid as --x1 A:B:N --x2 C:D:M, or a list as --pairs \"x1,x2;x1,x2\"")
    else:
        pairs = grid_pairs(parse_axis(args.x1, "x1"), parse_axis(args.x2, "x2"))
    reference = parse_pairs(args.reference)[0] if args.reference else None
    with make_executor(args.executor, **executor_options(args.executor, args.workers)) as executor:
        sweep = partial(sweep_thresholds, args.policy) if args.out is None else \
            partial(write_landscape, args.policy, args.out)
        result = sweep(pairs, args.episodes, args.seed, args.objective, reference, executor,
                       in_flight=args.workers if args.executor != "serial" else 1, progress_bar=not args.quiet)
    if args.json:
        return _print_result(result, True)
    rows = [f"{'x1':>6} {'x2':>6} {'mean':>9} {'paired_se':>9} {'reach':>6} {'falls':>6}  band_follow near/mid/far"]
    for c in result["cells"]:
        follow = "/".join("-" if v is None else f"{v:.2f}" for v in c["band_follow"].values())
        se = "-" if c["paired_se"] is None else f"{c['paired_se']:.2f}"
        rows.append(f"{c['x1']:>6.2f} {c['x2']:>6.2f} {c['mean']:>9.2f} {se:>9} {c['goal_reach_rate']:>6.2f} "
                    f"{c['fall_rate']:>6.2f}  {follow}")
    print(f"objective {result['objective']} ({'higher' if result['higher_is_better'] else 'lower'} is better), "
          f"{result['episodes']} episodes, seed {result['seed']}, reference {result['reference']}")
    print("\n".join(rows))
    return 0


def _cmd_discover_thresholds(args: argparse.Namespace) -> int:
    from skillswitch.config import load_yaml
    from skillswitch.evaluate.sweep import discover_thresholds, policy_objective
    from skillswitch.learn.executors import make_executor
    from skillswitch.learn.switching import switch_search_config
    from skillswitch.policies.multiskill import load_multiskill, trained_goal_config

    settings = load_yaml(args.config) if args.config else {}
    flags = {"population": args.population, "sigma0": args.sigma0, "eval_episodes": args.eval_episodes,
             "seed": args.seed, "fitness": args.objective, "generations": args.generations,
             "stop_std": args.stop_std}
    settings.update({k: v for k, v in flags.items() if v is not None})
    policy = load_multiskill(args.policy)
    settings.setdefault("fitness", policy_objective(policy))
    settings.setdefault("bounds", [0.0, trained_goal_config(policy).goal_distance_max])   # goals' range
    settings["candidate_fitness"] = "rollout"
    config = switch_search_config(**settings)
    with make_executor(config.executor, **config.executor_options()) as executor:
        record = discover_thresholds(args.policy, config, args.out, executor,
                                     progress_bar=not args.quiet)
    return _print_result({"out": args.out, "objective": config.fitness, **record}, True)


def _cmd_energetics(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.energetics import energetics, energetics_figure
    from skillswitch.npzio import write_text_atomic

    result, windows = energetics(args.policy, args.episodes, args.seed, progress_bar=not args.quiet)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "energetics.json", jsonio.dumps(result, indent=1) + "\n")
    energetics_figure(result, windows, out / "energetics.png")
    if args.json:
        return _print_result(result, True)
    for gait, g in result["gaits"].items():
        lo, hi = g["speed_range"] or (float("nan"),) * 2
        print(f"{gait:>7}: {g['windows']:4d} windows, speed {lo:.2f}-{hi:.2f} m/s (median {g['median_speed']:.2f}), "
              f"median CoT {g['median_cot']:.2f}")
    for name, s in result["switches"].items():
        print(f"{name}: shared speeds {s['shared_speeds']}, curves cross at {s['crossings'] or 'none'}")
    if "composite" in result:
        c = result["composite"]
        print(f"composite: x1 {c['x1']:.2f} m at {c['speed_at_x1']:.2f} m/s, x2 {c['x2']:.2f} m at {c['speed_at_x2']:.2f} m/s")
    print(f"wrote {out / 'energetics.json'} and {out / 'energetics.png'}")
    return 0


def _cmd_pipeline(args: argparse.Namespace) -> int:
    from skillswitch.pipeline import run_pipeline

    record = run_pipeline(args.out, args.config, resume=args.resume, executor=args.executor,
                          ray_address=args.ray_address or "", progress_bar=not args.quiet, stop_after=args.stop_after)
    return _print_result(record, True)


def _add_pipeline(sub) -> None:
    from skillswitch.config import describe
    from skillswitch.learn.executors import EXECUTORS
    from skillswitch.pipeline import PipelineConfig

    p = sub.add_parser(
        "pipeline", help="retrain every policy from scratch: experts, composite with CMA-ES, estimator, reports",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            "Stages: expert/recovery, expert/trot, expert/pace, expert/bound, expert/gallop (train + report SKILL "
            "into DIR/policies), multiskill (train-multiskill on DIR/policies + report multiskill), estimator "
            "(train-estimator on DIR/policies, shipped with its evaluation), report (report all into DIR/report).",
            "DIR/pipeline.json records the run: its commit, config hash, start, and per stage its status, config "
            "hash, init_from, env steps, updates and wall-clock.  kill -9 at any moment and --resume continues: a "
            "finished stage is never retrained; one whose recipe changed is retrained with everything downstream "
            "(announced on one line; its old outputs are moved to DIR/superseded/)."),
        epilog="config file keys (paths relative to the config file):\n" + describe(PipelineConfig))
    p.add_argument("--out", required=True, help="the run's directory, e.g. runs/pipeline")
    p.add_argument("--config", help="pipeline YAML (default: skillswitch/configs/pipeline.yaml's defaults, recipes in skillswitch/configs/)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--executor", choices=EXECUTORS,
                   help="where independent work runs: the five experts (serial: one after another in this process; "
                        "process: `workers` local processes; ray: Ray tasks) and the composite's CMA-ES candidates "
                        "(default: experts serial, candidates as the composite's recipe says)")
    p.add_argument("--ray-address", help="with --executor ray: a running cluster's address ('' starts a local Ray)")
    p.add_argument("--stop-after", metavar="STAGE",
                   help="stop once this stage is done (a stage's name, or experts); --resume goes on from there")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_pipeline)


def _cmd_ship(args: argparse.Namespace) -> int:
    from skillswitch.pipeline import ship

    for name in ship(args.run, args.to):
        print(f"shipped {Path(args.run) / 'policies' / name} -> {Path(args.to) / name}")
    print(f"wrote {Path(args.to) / 'pipeline.json'} (the run's record)")
    return 0


def _add_ship(sub) -> None:
    p = sub.add_parser(
        "ship", help="copy a finished pipeline run's policies into policies/, each naming the run",
        description=_paragraphs(
            "Every folder of DIR/policies replaces its namesake in --to whole; each policy's metadata "
            "(policy.json, multiskill.json, estimator.json) gets `pipeline`: the run, its commit, the stage and "
            "the stage's fingerprint, and the composite's expert hashes follow its stamped experts.  The run's "
            "record goes to --to/pipeline.json.  Nothing is written unless every stage of the run is done."))
    p.add_argument("--run", required=True, help="a finished `skillswitch pipeline` run directory, e.g. runs/pipeline")
    p.add_argument("--to", default="policies", help="where the policies go (default: policies)")
    p.set_defaults(func=_cmd_ship)


def _add_run_arguments(parser: argparse.ArgumentParser, default_out: str, resume_note: str = "") -> None:
    """The options every training command shares: budget, run directory, seed, resume, quiet."""
    from skillswitch.learn.train import TrainConfig

    _config_option(parser, TrainConfig, "steps", "train.steps", "in a staged recipe, whose train.init_from names a "
                   "first stage's config, every stage's, as --seed does")
    parser.add_argument("--out", help=f"run directory (default: {default_out})")
    _config_option(parser, TrainConfig, "seed", "train.seed", "in a staged recipe every stage's")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last complete checkpoint (the previous one if the "
                             "last is unreadable), with its saved config.yaml unless --config is given" + resume_note)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_info(sub) -> None:
    """`skillswitch info` and its options."""
    info = sub.add_parser("info", help="print the robot model's facts (mass, joints, standing height, rates)")
    info.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    info.set_defaults(func=_cmd_info)


def _add_train(sub) -> None:
    """`skillswitch train` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.sac_config import SACConfig
    from skillswitch.learn.train import TrainConfig
    from skillswitch.tasks.config import TaskConfig

    train = sub.add_parser("train", help="train one single skill with SAC, or several at once in one process",
                           formatter_class=argparse.RawDescriptionHelpFormatter,
                           description=_paragraphs(
                               "Train SKILL with SAC. The run directory gets config.yaml, TensorBoard logs (tb/), "
                               "metrics.jsonl, atomic checkpoints every epoch (checkpoint/) and the exported policy "
                               "(policy.npz + policy.json).",
                               "Several skills (e.g. `train recovery trot pace bound gallop --out DIR`) train in one "
                               "process, an epoch of each in turn, each into DIR/SKILL with its own config, curves and "
                               "checkpoints, from --config-dir/SKILL.yaml (default: the shipped recipes in skillswitch/configs/); "
                               "--resume continues every run that has a checkpoint and starts the others."),
                           epilog="config file sections and keys:\n train:\n" + describe(TrainConfig)
                                  + "\n task:\n" + describe(TaskConfig)
                                  + "\n sac:\n" + describe(SACConfig))
    train.add_argument("skill", nargs="+", help="recovery, trot, pace, bound or gallop; several: one run of each")
    train.add_argument("--config", help="YAML run config with sections train, task, sac (see skillswitch/configs/); one skill only")
    train.add_argument("--config-dir", metavar="DIR", help="several skills: the folder of their run configs, "
                                                           "DIR/SKILL.yaml (default: configs; on --resume each run's "
                                                           "own config.yaml)")
    _add_run_arguments(train, str(RUNS / "SKILL-seedS") + "; several skills: " + str(RUNS / "experts-seedS"))
    train.set_defaults(func=_cmd_train)


def _add_train_multiskill(sub) -> None:
    """`skillswitch train-multiskill` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.executors import EXECUTORS
    from skillswitch.learn.multiskill import CompositeConfig
    from skillswitch.learn.sac_config import SACConfig
    from skillswitch.learn.switching import SwitchSearchConfig
    from skillswitch.learn.train import TrainConfig
    from skillswitch.tasks.goal import GoalConfig

    multi = sub.add_parser(
        "train-multiskill", help="train the gating network over five frozen experts, with CMA-ES on the switch distances",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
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
            "(gating.npz + multiskill.json)."),
        epilog="config file sections and keys:\n train:\n" + describe(TrainConfig)
               + "\n goal (x1, x2 start at switch.x0; clocks come from the experts):\n" + describe(GoalConfig)
               + "\n composite:\n" + describe(CompositeConfig)
               + "\n switch:\n" + describe(SwitchSearchConfig)
               + "\n sac:\n" + describe(SACConfig))
    multi.add_argument("--experts", help="folder holding recovery/, trot/, pace/, bound/, gallop/ (e.g. policies); "
                                         "required except on --resume, which reads it from the run's config.yaml")
    multi.add_argument("--config", help="YAML run config with sections train, goal, sac, composite, switch "
                                        "(see skillswitch/configs/multiskill.yaml)")
    _add_run_arguments(multi, str(RUNS / "multiskill-seedS"), resume_note=" (the executor may change)")
    _config_option(multi, SwitchSearchConfig, "executor", "switch.executor", choices=EXECUTORS)
    _config_option(multi, SwitchSearchConfig, "ray_address", "switch.ray_address")
    multi.set_defaults(func=_cmd_train_multiskill)


def _add_train_estimator(sub) -> None:
    """`skillswitch train-estimator` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.estimator import EstimatorConfig
    from skillswitch.tasks.sensors import SensorConfig

    est = sub.add_parser(
        "train-estimator", help="collect (measured history, true velocity) pairs with the shipped policies and train "
                                "the velocity estimator",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            "Runs every expert in POLICIES/<skill> in its own task and the composite in POLICIES/multiskill in goal "
            "episodes (fallen starts, pushes, friction drawn per episode), observed through the sensor model, and "
            "fits an MLP from the measured history (gravity, angular velocity and joint positions now and two steps "
            "before, joint velocities: 66 values) to the trunk's linear velocity in the heading frame.",
            "The run directory gets config.yaml, pairs/ (each source's pairs), tb/, metrics.jsonl, checkpoint/ (every "
            "epoch) and the estimator (estimator.npz + estimator.json); copy those into policies/estimator to ship it."),
        epilog="config file sections and keys:\n train:\n" + describe(EstimatorConfig)
               + "\n sensors (default: the 'default' noise of eval --sensor-noise):\n" + describe(SensorConfig))
    est.add_argument("--policies", help="folder holding the five experts and multiskill/ (e.g. policies); required "
                                        "except on --resume")
    est.add_argument("--config", help="YAML run config with sections train, sensors")
    _config_option(est, EstimatorConfig, "pairs", "train.pairs")
    est.add_argument("--out", help=f"run directory (default: {RUNS / 'estimator'})")
    _config_option(est, EstimatorConfig, "seed", "train.seed")
    est.add_argument("--resume", action="store_true", help="continue the run in --out: sources already collected are "
                                                            "kept, training goes on from the last epoch")
    est.add_argument("--quiet", action="store_true", help="no progress bar")
    est.set_defaults(func=_cmd_train_estimator)


def _add_eval(sub) -> None:
    """`skillswitch eval` and its options."""
    from skillswitch.tasks.config import TASK_NAMES, TaskConfig
    from skillswitch.tasks.goal import SWITCH_PATTERNS, GoalConfig

    ev = sub.add_parser("eval", help="evaluate a trained single-skill or multi-skill policy with deterministic rollouts",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description=_paragraphs("Deterministic (mean-action) rollouts of a saved policy on seeds "
                                                "training never uses, all episodes as one batch of robots."),
                        epilog=_paragraphs(
                               "single skills: fall rate, forward speed, contact match, classified gait, return, cost of "
                               "transport, recovery success and time.",
                               "multiskill: episodes start standing with goals from the training distribution "
                               "(d ~ U(0, 15) m, any direction): goal_reach_rate (trunk within 0.5 m of the goal), "
                               "mean_time_to_goal_s, fall_rate, recovered_falls (upright again within 3 s); "
                               "goal_reach_rate_front from a second batch with goals within 45 deg of the initial heading; "
                               "and per band (near: d < x1, mid: x1..x2, far: >= x2; upright steps only) the fraction of steps "
                               "each expert has the largest gating weight, the mean weights and the gait the footfalls show.",
                               "switching: the paper's baseline on the same goal episodes and metrics: one expert at a time, "
                               "recovery while the trunk tilts past 60 deg, else --bands' expert for the distance band "
                               "(--x1, --x2), over the experts in --policy (e.g. policies).",
                               "both: transitions, the first batch's gait changes (the leading expert changing from "
                               "one gait to another, after 0.2 s of debounce) and around each (+-0.48 s) the peak "
                               "trunk acceleration and jerk, the drop in forward speed, the roll and pitch excursion, "
                               "and falls within 2 s after it (see docs/design.md)."))
    ev.add_argument("skill", help="what the policy was trained for: " + ", ".join(TASK_NAMES)
                    + ", multiskill, switching (the rule-switched baseline), or estimator (the velocity estimator "
                      "against leg odometry, every gait)")
    ev.add_argument("--policy", required=True, help="policy directory (or its policy.npz / policy.json); for multiskill "
                                                    "the folder with gating.npz and multiskill.json; for switching the "
                                                    "folder holding the five experts")
    goal = GoalConfig()
    ev.add_argument("--bands", metavar="NEAR,MID,FAR",
                    help=f"switching: the expert for each distance band (default: {','.join(SWITCH_PATTERNS)})")
    _config_option(ev, GoalConfig, "x1", note=f"switching: default the goal task's, {goal.x1}; multiskill: default the "
                   "policy's, and only for a gating network that observes its switch distances (goal.observe_thresholds)")
    _config_option(ev, GoalConfig, "x2", note=f"at most the goal task's goal_distance_max ({goal.goal_distance_max:g}); "
                   f"as --x1, switching default {goal.x2}")
    _config_option(ev, GoalConfig, "turn_gain", metavar="G",
                   note=f"switching only (default: the goal task's, {goal.turn_gain:g})")
    ev.add_argument("--episodes", type=_integer(1), default=20, help="episodes of 10 s (default: 20; multiskill runs two batches of N)")
    ev.add_argument("--seed", type=_integer(0), default=1_000_000, help="evaluation seed (default: 1000000, unused by training)")
    _config_option(ev, TaskConfig, "push_force", flag="--push", metavar="N", default=0.0,
                   note="for 0.1 s, every ~2 s")
    _config_option(ev, TaskConfig, "friction", metavar="F", default=1.0)
    ev.add_argument("--yaw-rate", type=_number(), metavar="R",
                    help="single skills trained with a turn command: the commanded yaw rate, rad/s (default: 0, straight)")
    ev.add_argument("--sensor-noise", metavar="default|none|FILE",
                    help="observe through the sensor model: none (exact, the default), default (an A1-like IMU and "
                         "encoders, docs/design.md) or a YAML file of its fields; eval estimator: default the noise "
                         "the estimator was trained with")
    ev.add_argument("--velocity", choices=("true", "estimated"),
                    help="the policy observes the true trunk velocity (default) or the velocity estimator's")
    ev.add_argument("--estimator", metavar="DIR", help="with --velocity estimated: the estimator (default: estimator/ "
                                                      "beside the policy, e.g. policies/estimator)")
    ev.add_argument("--experts", metavar="DIR", help="eval estimator: the folder of the five experts and multiskill/ "
                                                   "that run the episodes (default: the estimator folder's parent)")
    ev.add_argument("--figure", metavar="PNG", help="eval estimator: also plot estimate, odometry and truth over the "
                                                  "composite's showcase run (it gallops and is knocked over)")
    ev.add_argument("--json", action="store_true", help="print one JSON object (default: a table)")
    ev.set_defaults(func=_cmd_eval)


def _add_report(sub) -> None:
    """`skillswitch report` and its options."""
    from skillswitch.tasks.config import TASK_NAMES

    rep = sub.add_parser("report", help="ship a trained skill or multi-skill policy: policy, config, eval.json, figures, "
                                            "video; or (report all) the whole evaluation as one HTML page",
                         formatter_class=argparse.RawDescriptionHelpFormatter,
                         description=_paragraphs("Copy a run's policy and config into a folder and add eval.json "
                                                 "(`skillswitch eval SKILL --json`), figures and video.mp4."),
                         epilog=_paragraphs(
                                "single skills: policy.npz, policy.json, config.yaml, eval.json, learning_curve.png, "
                                "footfalls.png, video.mp4.",
                                "multiskill: gating.npz, multiskill.json (expert paths rewritten relative to --out, "
                                "hashes kept), config.yaml, cma_history.json and cma_es.png (if the run has a CMA-ES "
                                "history), learning_curve.png (if it has metrics.jsonl), eval.json, and from a 20 s "
                                "showcase run (a goal jumping away, one forced fall) showcase.png (speed, expert weights, "
                                "distance bands, roll and pitch), weight_bars.png, footfalls.png and video.mp4.",
                                "all: the whole evaluation of --policies as one page, OUT/index.html (default "
                                "report/index.html), with its figures and videos beside it and OUT/report.json: each "
                                "expert's shipped eval.json and robustness.json beside a re-evaluation now; the "
                                "composite against the rule-switched baseline on unseen episodes, transitions included; "
                                "both showcases with videos; weight bars, CMA-ES curves. It takes minutes; --quick "
                                "in seconds."))
    rep.add_argument("skill", help="what the run trained: " + ", ".join(TASK_NAMES) + ", or multiskill; or all: the "
                                    "whole evaluation of --policies as one HTML page")
    rep.add_argument("--run", help="report SKILL (required): run directory of `skillswitch train` (for multiskill: the "
                                   "folder with gating.npz, multiskill.json and config.yaml)")
    rep.add_argument("--out", help="destination folder (default: policies/SKILL; report all: report); a folder that "
                                   "already holds another policy is only replaced with --force")
    rep.add_argument("--force", action="store_true", help="report SKILL: replace a different policy in --out, even one "
                                                          "that a composite beside it depends on")
    rep.add_argument("--video-seconds", type=_number(0.0, 60.0, lo_open=True), metavar="S",
                     help="report SKILL: length of video.mp4 (default: 8 s; multiskill: of the showcase run its "
                          "figures and video show, default 20 s)")
    rep.add_argument("--episodes", type=_integer(1), help="evaluation episodes for eval.json (default: 20); report all: "
                                                          "episodes per batch for the composite and the baseline "
                                                          "(default: 30)")
    rep.add_argument("--policies", help="report all: the folder of shipped policies, five experts and multiskill/ "
                                        "(default: policies)")
    rep.add_argument("--seed", type=_integer(0), help="report all: the evaluation seed (default: 3000000, which no "
                                                      "training run and no shipped eval.json used)")
    rep.add_argument("--expert-episodes", type=_integer(0), metavar="N",
                     help="report all: episodes of each expert's re-evaluation beside its shipped numbers "
                          "(default: 10; 0: shipped numbers only)")
    rep.add_argument("--quick", action="store_true", help="report all: 2 episodes of 2 s, a 2 s showcase, 160x120 "
                                                          "videos; checks the page is whole in seconds (the page says so)")
    rep.add_argument("--quiet", action="store_true", help="report all: no progress bar")
    rep.set_defaults(func=_cmd_report)


def _add_sweep_thresholds(sub) -> None:
    """`skillswitch sweep-thresholds` and its options."""
    from skillswitch.learn.executors import EXECUTORS
    from skillswitch.tasks.objectives import OBJECTIVES

    sweep = sub.add_parser(
        "sweep-thresholds", help="the objective landscape of a composite over switch distances (x1, x2)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            "Every cell runs the same deterministic goal episodes (one seed: the same goals and starts) with the "
            "composite's gating network told the cell's switch distances (it must observe them: "
            "goal.observe_thresholds). Per cell: the objective's per-episode mean, its paired standard error against "
            "the reference cell (the standard error of the per-episode difference), goal reach and fall rates, and "
            "band_follow (per band, the fraction of its steps whose largest gating weight is the band's expert: "
            "trot near, bound mid, gallop far).",
            "objectives: " + "; ".join(f"{o.name}: {o.help}" for o in OBJECTIVES.values())))
    sweep.add_argument("--policy", required=True, help="the composite's folder (gating.npz + multiskill.json)")
    sweep.add_argument("--x1", metavar="A:B:N", help="grid: N values of x1 from A to B m (inclusive)")
    sweep.add_argument("--x2", metavar="C:D:M", help="grid: M values of x2 from C to D m; cells with x1 >= x2 are left out")
    sweep.add_argument("--pairs", metavar="X1,X2;...", help="a list of cells instead of the grid")
    sweep.add_argument("--reference", metavar="X1,X2", help="the cell paired_se is taken against (default: the first)")
    sweep.add_argument("--episodes", type=_integer(2), default=50, help="episodes per cell, shared by every cell (default: 50)")
    sweep.add_argument("--seed", type=_integer(0), default=1_000_000, help="episode seed (default: 1000000, unused by training)")
    _objective_option(sweep)
    sweep.add_argument("--out", help="folder for sweep.json and landscape.png (the heatmap, with the CMA-ES path of the "
                                     "policy's cma_history.json drawn on it)")
    sweep.add_argument("--executor", choices=EXECUTORS, default="serial", help="where cells run (default: serial)")
    sweep.add_argument("--workers", type=_integer(1), default=2, help="process / ray: cells at once (default: 2)")
    sweep.add_argument("--json", action="store_true", help="print one JSON object (default: a table)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_cmd_sweep_thresholds)


def _add_discover_thresholds(sub) -> None:
    """`skillswitch discover-thresholds` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.switching import SwitchSearchConfig

    discover = sub.add_parser(
        "discover-thresholds", help="CMA-ES over the switch distances of a trained composite, the policy fixed",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            "For a composite whose gating network observes its switch distances: CMA-ES over (x1, x2), each "
            "candidate scored by the composite told its thresholds on --eval-episodes episodes of the training task "
            "that every candidate of a generation shares (switch.candidate_fitness rollout; with fixed_episodes: true "
            "in --config, every generation the same episodes), on an objective of sweep-thresholds. The policy does "
            "not change, so the fitness differences are the thresholds' alone. It stops after --generations, or "
            "sooner once both thresholds' standard deviations are below --stop-std. "
            "Writes OUT/cma_history.json after every generation (rerun the same command to continue) and "
            "OUT/cma_es.png; `sweep-thresholds --policy` on a copy of the composite with the found thresholds, "
            "or `eval multiskill --x1 --x2`, checks the result on other episodes."),
        epilog="config file keys (the switch section of a multi-skill run config):\n" + describe(SwitchSearchConfig))
    discover.add_argument("--policy", required=True, help="the composite's folder (gating.npz + multiskill.json)")
    discover.add_argument("--config", help="YAML of switch-search keys (population, sigma0, x0, bounds, seed, ...)")
    _config_option(discover, SwitchSearchConfig, "generations", note="at most this many (default: the config's, "
                   "else 30)")
    _config_option(discover, SwitchSearchConfig, "stop_std")
    _config_option(discover, SwitchSearchConfig, "population")
    _config_option(discover, SwitchSearchConfig, "sigma0")
    _config_option(discover, SwitchSearchConfig, "eval_episodes")
    _config_option(discover, SwitchSearchConfig, "seed")
    _objective_option(discover)
    discover.add_argument("--out", required=True, help="folder for cma_history.json and cma_es.png")
    discover.add_argument("--quiet", action="store_true", help="no progress bar")
    discover.set_defaults(func=_cmd_discover_thresholds)


def _add_energetics(sub) -> None:
    """`skillswitch energetics` and its options."""
    energy = sub.add_parser(
        "energetics", help="each gait's cost of transport against speed, and the composite's speed at its switches",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            "Deterministic episodes of each gait expert (half calm, half under 50 N pushes), cut into 1 s windows: "
            "per window the speed and the mechanical cost of transport (joint work / (m g path)); per 0.1 m/s bin the "
            "median. Where two gaits' curves cross is where an energy-minimising animal would switch (Hoyt and Taylor "
            "1981). With a composite in POLICY/multiskill, also its forward speed against the distance to the goal, "
            "so its switch distances read as speeds."))
    energy.add_argument("--policy", required=True, help="folder holding trot/, pace/, bound/, gallop/ (and multiskill/)")
    energy.add_argument("--episodes", type=_integer(2), default=10, help="episodes per gait and for the composite (default: 10)")
    energy.add_argument("--seed", type=_integer(0), default=1_000_000, help="episode seed (default: 1000000)")
    energy.add_argument("--out", default="energetics", help="folder for energetics.json and energetics.png (default: energetics)")
    energy.add_argument("--json", action="store_true", help="print one JSON object")
    energy.add_argument("--quiet", action="store_true", help="no progress bar")
    energy.set_defaults(func=_cmd_energetics)


def _add_play(sub) -> None:
    """`skillswitch play` and its options."""
    play = sub.add_parser("play", help="steer the composite: move its goal with the arrow keys in the MuJoCo viewer, "
                                       "or film a scripted session headless",
                          formatter_class=argparse.RawDescriptionHelpFormatter,
                          description=_paragraphs(
                              "One robot runs the composite towards a goal held a set distance away in a set compass "
                              "direction (a red ball). Up / down: the goal 1 m further / nearer (0 to 15 m; the gait "
                              "follows the distance band: trot near, bound in the middle, gallop far; at 0 m it "
                              "stands); left / right: the direction 30 deg to the left / right.",
                              "Without --record it opens the MuJoCo viewer (needs a display) and runs in real time "
                              "until the window closes or --seconds pass. With --record FILE.mp4 it runs headless, "
                              "pressing --script's keys."),
                          epilog=_paragraphs("script file: one press a line, 'TIME_S KEY' (KEY: up, down, left, right), "
                                             "'#' starts a comment; e.g. '2.0 up' presses up at 2 s."))
    play.add_argument("--policy", required=True, help="the composite's folder (gating.npz, multiskill.json), e.g. "
                                                      "policies/multiskill")
    play.add_argument("--script", help="key presses at given times (see below); in the viewer too, beside your own")
    play.add_argument("--record", metavar="FILE.mp4", help="run headless and film the run to this MP4")
    play.add_argument("--seconds", type=_number(0.0, lo_open=True), metavar="S",
                      help="how long to run (default: viewer, until closed; headless, 3 s after the last press)")
    play.add_argument("--size", type=_size, default=(640, 480), metavar="WxH",
                      help="--record's frame size in pixels (default: 640x480)")
    play.add_argument("--quiet", action="store_true", help="no progress bars")
    play.set_defaults(func=_cmd_play)


def _add_export(sub) -> None:
    """`skillswitch export` and its options."""
    from skillswitch.policies.onnx_export import FORMATS

    exp = sub.add_parser("export", help="write a saved expert, composite or velocity estimator as one ONNX graph",
                         description=_paragraphs(
                             "An expert (policy.json): obs -> action, mean, log_std. A composite (multiskill.json): one "
                             "graph of the gating network, the five experts and their MCP product: obs -> action, mean, "
                             "log_std, weights. An estimator (estimator.json): x -> velocity. The model's metadata_props "
                             "hold the observation layout, action scale, nominal pose, control rate and expert hashes "
                             "(JSON values). Needs the onnx package (pip install 'skillswitch[export]')."))
    exp.add_argument("--policy", required=True, help="the folder of the expert, composite or estimator")
    exp.add_argument("--format", choices=FORMATS, default="onnx", help="output format (default: onnx)")
    exp.add_argument("--out", metavar="FILE", help="output file (default: POLICY/policy.onnx, multiskill.onnx or "
                                                   "estimator.onnx)")
    exp.set_defaults(func=_cmd_export)


def _add_bench(sub) -> None:
    """`skillswitch bench` and its options."""
    bench = sub.add_parser("bench", help="measure throughput (env: our env vs raw MuJoCo; learner: our SAC vs SB3)")
    bench.add_argument("what", choices=["env", "learner"], help="what to benchmark")
    bench.add_argument("--task", default="trot", help="env bench: the task whose env is timed (default: trot)")
    bench.add_argument("--seconds", type=_number(0.0, lo_open=True), default=3.0, help="time per measurement, seconds (default: 3)")
    bench.add_argument("--repeats", type=_integer(1), default=3, help="interleaved repeats; the median is reported (default: 3)")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.set_defaults(func=_cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: one `_add_COMMAND(sub)` per command, beside its `_cmd_COMMAND`."""
    parser = _Parser(
        prog="skillswitch",
        description="Multi-skill quadruped locomotion for a simulated Unitree A1.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_info, _add_train, _add_train_multiskill, _add_train_estimator, _add_eval, _add_report,
                _add_sweep_thresholds, _add_discover_thresholds, _add_energetics, _add_play, _add_export, _add_bench,
                _add_pipeline, _add_ship):
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)   # importing skillswitch chose a headless GL backend
    try:
        return args.func(args)
    except SkillswitchError as err:
        print(f"skillswitch: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
