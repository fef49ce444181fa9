"""`skillswitch sweep-thresholds`, `discover-thresholds`: a trained composite's switch distances, its policy fixed."""
from __future__ import annotations

import argparse
from functools import partial

from skillswitch.cli.common import add_command, config_option, integer, objective_option, print_result
from skillswitch.errors import SkillswitchError


def add_commands(sub) -> None:
    add_sweep_thresholds(sub)
    add_discover_thresholds(sub)


def add_sweep_thresholds(sub) -> None:
    """`skillswitch sweep-thresholds` and its options."""
    from skillswitch.learn.executors import EXECUTORS
    from skillswitch.tasks.objectives import OBJECTIVES

    sweep = add_command(
        sub, "sweep-thresholds", "the objective landscape of a composite over switch distances (x1, x2)",
        "Every cell runs the same deterministic goal episodes (one seed: the same goals and starts) with the "
        "composite's gating network told the cell's switch distances (it must observe them: "
        "goal.observe_thresholds). Per cell: the objective's per-episode mean, its paired standard error against "
        "the reference cell (the standard error of the per-episode difference), goal reach and fall rates, and "
        "band_follow (per band, the fraction of its steps whose largest gating weight is the band's expert: "
        "trot near, bound mid, gallop far).",
        "objectives: " + "; ".join(f"{o.name}: {o.help}" for o in OBJECTIVES.values()))
    sweep.add_argument("--policy", required=True, help="the composite's folder (gating.npz + multiskill.json)")
    sweep.add_argument("--x1", metavar="A:B:N", help="grid: N values of x1 from A to B m (inclusive)")
    sweep.add_argument("--x2", metavar="C:D:M", help="grid: M values of x2 from C to D m; cells with x1 >= x2 are left out")
    sweep.add_argument("--pairs", metavar="X1,X2;...", help="a list of cells instead of the grid")
    sweep.add_argument("--reference", metavar="X1,X2", help="the cell paired_se is taken against (default: the first)")
    sweep.add_argument("--episodes", type=integer(2), default=50, help="episodes per cell, shared by every cell (default: 50)")
    sweep.add_argument("--seed", type=integer(0), default=1_000_000, help="episode seed (default: 1000000, unused by training)")
    objective_option(sweep)
    sweep.add_argument("--out", help="folder for sweep.json and landscape.png (the heatmap, with the CMA-ES path of the "
                                     "policy's cma_history.json drawn on it)")
    sweep.add_argument("--executor", choices=EXECUTORS, default="serial", help="where cells run (default: serial)")
    sweep.add_argument("--workers", type=integer(1), default=2, help="process / ray: cells at once (default: 2)")
    sweep.add_argument("--json", action="store_true", help="print one JSON object (default: a table)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_cmd_sweep_thresholds)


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
        return print_result(result, True)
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


def add_discover_thresholds(sub) -> None:
    """`skillswitch discover-thresholds` and its options."""
    from skillswitch.config import describe
    from skillswitch.learn.switch_config import SwitchSearchConfig

    discover = add_command(
        sub, "discover-thresholds", "CMA-ES over the switch distances of a trained composite, the policy fixed",
        "For a composite whose gating network observes its switch distances: CMA-ES over (x1, x2), each "
        "candidate scored by the composite told its thresholds on --eval-episodes episodes of the training task "
        "that every candidate of a generation shares (switch.candidate_fitness rollout; with fixed_episodes: true "
        "in --config, every generation the same episodes), on an objective of sweep-thresholds. The policy does "
        "not change, so the fitness differences are the thresholds' alone. It stops after --generations, or "
        "sooner once both thresholds' standard deviations are below --stop-std. "
        "Writes OUT/cma_history.json after every generation (rerun the same command to continue) and "
        "OUT/cma_es.png; `sweep-thresholds --policy` on a copy of the composite with the found thresholds, "
        "or `eval multiskill --x1 --x2`, checks the result on other episodes.",
        epilog="config file keys (the switch section of a multi-skill run config):\n" + describe(SwitchSearchConfig))
    discover.add_argument("--policy", required=True, help="the composite's folder (gating.npz + multiskill.json)")
    discover.add_argument("--config", help="YAML of switch-search keys (population, sigma0, x0, bounds, seed, ...)")
    config_option(discover, SwitchSearchConfig, "generations", note="at most this many (default: the config's, "
                   "else 30)")
    config_option(discover, SwitchSearchConfig, "stop_std")
    config_option(discover, SwitchSearchConfig, "population")
    config_option(discover, SwitchSearchConfig, "sigma0")
    config_option(discover, SwitchSearchConfig, "eval_episodes")
    config_option(discover, SwitchSearchConfig, "seed")
    objective_option(discover)
    discover.add_argument("--out", required=True, help="folder for cma_history.json and cma_es.png")
    discover.add_argument("--quiet", action="store_true", help="no progress bar")
    discover.set_defaults(func=_cmd_discover_thresholds)


def _cmd_discover_thresholds(args: argparse.Namespace) -> int:
    from skillswitch.config import load_yaml
    from skillswitch.evaluate.sweep import discover_thresholds, policy_objective
    from skillswitch.learn.executors import make_executor
    from skillswitch.learn.switch_config import switch_search_config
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
    return print_result({"out": args.out, "objective": config.fitness, **record}, True)
