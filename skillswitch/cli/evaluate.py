"""`skillswitch eval SKILL | multiskill | switching | estimator`: deterministic rollouts of a saved policy."""
from __future__ import annotations

import argparse
from pathlib import Path

from skillswitch.cli.common import (add_command, config_option, integer, json_option, number, print_result, quiet_option,
                                    subcommands)
from skillswitch.errors import SkillswitchError

ROLLOUTS = "Deterministic (mean-action) rollouts of a saved policy on seeds training never uses, all episodes as " \
           "one batch of robots."
TRANSITIONS = "transitions: the first batch's gait changes (the leading expert changing from one gait to another, " \
              "after 0.2 s of debounce) and around each (+-0.48 s) the peak trunk acceleration and jerk, the drop in " \
              "forward speed, the roll and pitch excursion, and falls within 2 s after it (see docs/design.md)."


def add_commands(sub) -> None:
    from skillswitch.tasks.config import TASK_NAMES

    ev = add_command(sub, "eval", "evaluate a saved expert, composite, the rule-switched baseline or the velocity "
                                  "estimator with deterministic rollouts", ROLLOUTS)
    kinds = subcommands(ev, "skill", "POLICY")
    for skill in TASK_NAMES:
        add_eval_skill(kinds, skill)
    add_eval_multiskill(kinds)
    add_eval_switching(kinds)
    add_eval_estimator(kinds)
    add_sim2sim(sub)
    add_robustness(sub)


def add_robustness(sub) -> None:
    """`skillswitch robustness`: the policies under each deployment condition alone, then all together."""
    from skillswitch.evaluate.robustness import DEFAULT_SEED

    p = add_command(sub, "robustness", "evaluate shipped policies under each deployment condition alone and all "
                                       "together",
                    "One row per condition at a stated magnitude: latency 20 ms, the action one policy step late, "
                    "kp x0.8, torque limit x0.7, joint damping +0.5, armature +0.01, trunk CoM 3 cm off, link masses "
                    "x1.1, contact solref 0.04 s, floor friction 0.4, the estimated velocity with the default sensor "
                    "noise (when an estimator lies beside the policies), then all together (--perturb deploy with "
                    "the estimated velocity).  Every row runs the same deterministic episodes.  Per expert: falls, "
                    "contact match and forward speed (recovery: get-up success); the composite: goal reach, goals "
                    "ahead reached and episodes with a fall.")
    p.add_argument("--policy", required=True, help="an expert's folder (policies/trot), the composite's "
                                                   "(policies/multiskill) or a folder of them (policies)")
    p.add_argument("--episodes", type=integer(1), default=10,
                   help="episodes of 10 s per policy and condition (default: 10; two batches for the composite)")
    p.add_argument("--seed", type=integer(0), default=DEFAULT_SEED,
                   help=f"evaluation seed (default: {DEFAULT_SEED}, unused by training and the other evaluations)")
    p.add_argument("--out", metavar="JSON", help="also write the result there (the report page shows "
                                                "POLICIES/deployment.json)")
    p.add_argument("--figure", metavar="PNG", help="also plot falls and contact match (goal reach for the composite) "
                                                  "per condition")
    quiet_option(p)
    json_option(p)
    p.set_defaults(func=_cmd_robustness)


def _cmd_robustness(args: argparse.Namespace) -> int:
    from skillswitch import jsonio
    from skillswitch.evaluate.robustness import format_robustness, robustness
    from skillswitch.npzio import write_text_atomic

    result = robustness(args.policy, episodes=args.episodes, seed=args.seed, progress_bar=not args.quiet)
    if args.out:
        write_text_atomic(Path(args.out), jsonio.dumps(result, indent=2) + "\n")
    if args.figure:
        from skillswitch.evaluate.figures import robustness_figure

        robustness_figure(result, args.figure)
    if args.json:
        return print_result(result, True)
    print(format_robustness(result))
    return 0


def add_sim2sim(sub) -> None:
    """`skillswitch sim2sim`: a shipped policy in a second simulator."""
    from skillswitch.evaluate.sim2sim import SIMULATORS

    p = add_command(sub, "sim2sim", "evaluate a shipped expert or the composite in a second simulator",
                    "A shipped policy in its own task, seeds and metrics (those of eval), with the physics "
                    "swapped: pybullet steps pybullet_data's A1 (a model this project did not write) at 1 kHz "
                    "through our PD at our gains, 40 physics steps per policy step; mujoco is our own eval, "
                    "the baseline.  Needs the sim2sim extra (pybullet).  docs/sim2sim.md lists what differs "
                    "between the two models and simulators.")
    p.add_argument("--policy", required=True, help="an expert's folder (policies/trot) or the composite's "
                                                   "(policies/multiskill)")
    p.add_argument("--simulator", choices=SIMULATORS, default="pybullet", help="the physics (default: pybullet)")
    _episode_options(p, "; goals for the composite")
    json_option(p)
    p.set_defaults(func=_cmd_sim2sim)


def _cmd_sim2sim(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.sim2sim import sim2sim

    return print_result(sim2sim(args.policy, args.simulator, episodes=args.episodes, seed=args.seed), args.json)


# ---------------------------------------------------------------- options several forms share
def _episode_options(parser: argparse.ArgumentParser, episodes_note: str = "") -> None:
    parser.add_argument("--episodes", type=integer(1), default=20, help=f"episodes of 10 s (default: 20{episodes_note})")
    parser.add_argument("--seed", type=integer(0), default=1_000_000,
                        help="evaluation seed (default: 1000000, unused by training)")


def _world_options(parser: argparse.ArgumentParser) -> None:
    from skillswitch.tasks.config import TaskConfig

    config_option(parser, TaskConfig, "push_force", flag="--push", metavar="N", default=0.0, note="for 0.1 s, every ~2 s")
    config_option(parser, TaskConfig, "friction", metavar="F", default=1.0)


def _sensor_options(parser: argparse.ArgumentParser, note: str = "") -> None:
    parser.add_argument("--sensor-noise", metavar="default|none|FILE",
                        help="observe through the sensor model: none (exact, the default), default (an A1-like IMU "
                             "and encoders, docs/design.md) or a YAML file of its fields" + note)


def _velocity_options(parser: argparse.ArgumentParser, beside: str) -> None:
    parser.add_argument("--velocity", choices=("true", "estimated"),
                        help="the policy observes the true trunk velocity (default) or the velocity estimator's")
    parser.add_argument("--estimator", metavar="DIR",
                        help=f"with --velocity estimated: the estimator (default: estimator/ {beside}, e.g. "
                             "policies/estimator)")


def _sensing(args: argparse.Namespace, policies: Path):
    """The evaluation's `wrap` from --sensor-noise, --velocity and --estimator (None: the exact observations);
    the estimator by default in `policies`/estimator."""
    from skillswitch.tasks.sensors import sensing, sensor_config

    if args.estimator is not None and args.velocity != "estimated":
        raise SkillswitchError("--estimator applies with --velocity estimated only")
    estimator = None
    if args.velocity == "estimated":
        from skillswitch.policies.estimator import load_estimator

        estimator = load_estimator(args.estimator or policies / "estimator")
    return sensing(sensor_config(args.sensor_noise or "none"), estimator, args.seed)


def _sensing_result(args: argparse.Namespace) -> dict:
    """What the result says of how the policy observed (nothing for the exact state: the output is as before)."""
    if args.sensor_noise in (None, "none") and args.velocity in (None, "true"):
        return {}
    return {"sensor_noise": args.sensor_noise or "none", "velocity": args.velocity or "true"}


def _deployment_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--perturb", metavar="PRESET|FILE",
                        help="deployment conditions drawn per episode (docs/design.md): none (the nominal model, the "
                             "default), deploy (latency, delay and every model randomization at the recipes' ranges) "
                             "or a YAML file of DeploymentConfig fields")
    parser.add_argument("--latency-ms", metavar="A:B",
                        help="action latency drawn per episode from [A, B] ms (0 to 39; the new joint targets reach "
                             "the PD that far into the 40 ms policy step), replacing --perturb's")


def _deployment(args: argparse.Namespace):
    """The DeploymentConfig of --perturb and --latency-ms."""
    import dataclasses

    from skillswitch.tasks.deployment import deployment_config, latency_range

    config = deployment_config(args.perturb or "none")
    if args.latency_ms is not None:
        config = dataclasses.replace(config, latency_ms=latency_range(args.latency_ms))
    return config


def _deployment_result(args: argparse.Namespace, config) -> dict:
    """What the result says of the deployment conditions (nothing for the nominal model: the output is as before)."""
    from skillswitch.tasks.deployment import NOMINAL, deployment_changes

    if config == NOMINAL:
        return {}
    return {"perturb": args.perturb or "none", "deployment": deployment_changes(config)}


# ---------------------------------------------------------------- eval SKILL
def add_eval_skill(kinds, skill: str) -> None:
    p = add_command(kinds, skill, f"evaluate a saved {skill} expert", ROLLOUTS,
                    "Reports fall rate, forward speed, contact match, classified gait, return, cost of transport, "
                    "get-up success and time.")
    p.add_argument("--policy", required=True, help="policy directory (or its policy.npz / policy.json)")
    _episode_options(p)
    _world_options(p)
    p.add_argument("--yaw-rate", type=number(), default=0.0, metavar="R",
                   help="for an expert trained with a turn command: the commanded yaw rate, rad/s (default: 0, "
                        "straight)")
    p.add_argument("--speed", type=number(0.0), default=None, metavar="V",
                   help="for an expert trained with a speed command: the commanded forward speed, m/s (default: its "
                        "target speed)")
    _sensor_options(p)
    _velocity_options(p, "beside the policy's folder")
    _deployment_options(p)
    json_option(p)
    p.set_defaults(func=_cmd_eval_skill)


def _cmd_eval_skill(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import load_policy

    policy = load_policy(args.policy)
    folder = Path(args.policy) if Path(args.policy).is_dir() else Path(args.policy).parent
    deployment = _deployment(args)
    config = evaluation_config(policy, args.skill, friction=args.friction, push=args.push, yaw_rate=args.yaw_rate,
                               deployment=deployment, speed=args.speed)
    result = evaluate(config, policy.act, episodes=args.episodes, seed=args.seed, wrap=_sensing(args, folder.parent))
    return print_result({**result, **_sensing_result(args), **_deployment_result(args, deployment),
                         "policy": str(args.policy)}, args.json)


# ---------------------------------------------------------------- eval multiskill, eval switching
GOAL_EPISODES = "Episodes start standing with goals from the training distribution (d ~ U(0, 15) m, any " \
                "direction): goal_reach_rate (trunk within 0.5 m of the goal), mean_time_to_goal_s, fall_rate, " \
                "recovered_falls (upright again within 3 s); goal_reach_rate_front from a second batch with goals " \
                "within 45 deg of the initial heading; and per band (near: d < x1, mid: x1..x2, far: >= x2; " \
                "upright steps only) the fraction of steps each expert has the largest gating weight, the mean " \
                "weights and the gait the footfalls show; by_bearing: per cell of the goal's bearing off the initial " \
                "heading (|deg| 0-45, 45-90, 90-135, 135-180) and distance (0-5, 5-10, 10-15 m) the episodes, reach, " \
                "mean_time_s (over the reached) and falls (fraction with a fall)."


def add_eval_multiskill(kinds) -> None:
    from skillswitch.tasks.goal import GoalConfig

    goal = GoalConfig()
    p = add_command(kinds, "multiskill", "evaluate a saved composite on goal-reaching episodes", ROLLOUTS,
                    GOAL_EPISODES, TRANSITIONS)
    p.add_argument("--policy", required=True, help="the composite's folder (gating.npz and multiskill.json)")
    config_option(p, GoalConfig, "x1", note="default the policy's; only for a gating network that observes its "
                  "switch distances (goal.observe_thresholds)")
    config_option(p, GoalConfig, "x2", note=f"at most the goal task's goal_distance_max ({goal.goal_distance_max:g}); "
                  "as --x1")
    _goal_options(p)
    _velocity_options(p, "beside the composite's folder")
    json_option(p)
    p.set_defaults(func=_cmd_eval_goal)


def add_eval_switching(kinds) -> None:
    from skillswitch.tasks.goal import SWITCH_PATTERNS, GoalConfig

    goal = GoalConfig()
    p = add_command(kinds, "switching", "evaluate the rule-switched baseline on the composite's goal episodes",
                    ROLLOUTS, "The paper's baseline on the same goal episodes and metrics as eval multiskill: one "
                    "expert at a time, recovery while the trunk tilts past 60 deg, else --bands' expert for the "
                    "distance band (--x1, --x2), over the experts in --policy (e.g. policies).", GOAL_EPISODES,
                    TRANSITIONS)
    p.add_argument("--policy", required=True, help="the folder holding the five experts (e.g. policies)")
    p.add_argument("--bands", metavar="NEAR,MID,FAR", default=",".join(SWITCH_PATTERNS),
                   help=f"the expert for each distance band (default: {','.join(SWITCH_PATTERNS)})")
    config_option(p, GoalConfig, "x1", note=f"default the goal task's, {goal.x1}")
    config_option(p, GoalConfig, "x2", note=f"at most the goal task's goal_distance_max ({goal.goal_distance_max:g}); "
                  f"default {goal.x2}")
    config_option(p, GoalConfig, "turn_gain", metavar="G", note=f"default the goal task's, {goal.turn_gain:g}")
    _goal_options(p)
    _velocity_options(p, "in --policy")
    json_option(p)
    p.set_defaults(func=_cmd_eval_goal)


def _goal_options(parser: argparse.ArgumentParser) -> None:
    _episode_options(parser, "; two batches of N")
    parser.add_argument("--episode-s", type=number(0.04), default=None, metavar="S",
                        help="episode length, s (default: the goal task's 10 s); far goals behind need more")
    parser.add_argument("--near-goals", action="store_true",
                        help="also the near-goal ring probe (near_goals): a goal at each of 0.6-4 m x every 30 deg off "
                             "the initial heading, reached within 2 d / v + 2 s (v: the trot's speed)?")
    _world_options(parser)
    _sensor_options(parser)
    _deployment_options(parser)


def _cmd_eval_goal(args: argparse.Namespace) -> int:
    from skillswitch.robot.constants import CONTROL_HZ
    from skillswitch.evaluate.multiskill import evaluate_multiskill, format_bands, format_by_bearing
    from skillswitch.evaluate.transitions import format_transitions
    from skillswitch.policies.multiskill import load_multiskill, switching_policy

    switching = args.skill == "switching"
    deployment = _deployment(args)
    if switching:
        policy = switching_policy(args.policy, tuple(args.bands.split(",")), args.x1, args.x2, args.turn_gain)
    else:
        policy = load_multiskill(args.policy)
    moved = (None, None) if switching else (args.x1, args.x2)   # the baseline's are in its metadata
    policies = Path(args.policy) if switching else Path(args.policy).parent
    steps = None if args.episode_s is None else int(round(args.episode_s * CONTROL_HZ))
    result = evaluate_multiskill(policy, episodes=args.episodes, seed=args.seed, push=args.push, friction=args.friction,
                                 episode_steps=steps, thresholds=moved, wrap=_sensing(args, policies),
                                 deployment=deployment)
    result = {**result, **_sensing_result(args), **_deployment_result(args, deployment), "policy": str(args.policy)}
    if args.near_goals:
        from skillswitch.evaluate.near_goals import near_goal_probe

        result["near_goals"] = near_goal_probe(policy, seed=args.seed, wrap=_sensing(args, policies),
                                               friction=args.friction, push_force=args.push, deployment=deployment,
                                               **({} if steps is None else {"episode_steps": steps}))
    if switching:
        from skillswitch.tasks.goal import BANDS

        result["band_experts"] = dict(zip(BANDS, policy.bands))
    if args.json:
        return print_result(result, True)
    print_result({k: v for k, v in result.items() if k not in ("bands", "transitions", "by_bearing", "near_goals")}, False)
    print(format_bands(result["bands"]))
    print(format_by_bearing(result["by_bearing"]))
    if args.near_goals:
        from skillswitch.evaluate.near_goals import format_near_goals

        print(format_near_goals(result["near_goals"]))
    print(format_transitions(result["transitions"]))
    return 0


# ---------------------------------------------------------------- eval estimator
def add_eval_estimator(kinds) -> None:
    p = add_command(kinds, "estimator", "evaluate the velocity estimator against leg odometry, every gait",
                    "Per gait (the five experts in their own tasks, the composite in goal episodes) the estimator's "
                    "and leg odometry's errors against the true trunk velocity in the heading frame.")
    p.add_argument("--policy", required=True, help="the estimator's folder (estimator.npz and estimator.json)")
    p.add_argument("--experts", metavar="DIR", help="the folder of the five experts and multiskill/ that run the "
                                                   "episodes (default: the estimator folder's parent)")
    p.add_argument("--figure", metavar="PNG", help="also plot estimate, odometry and truth over the composite's "
                                                  "showcase run (it gallops and is knocked over)")
    _episode_options(p)
    _sensor_options(p, " (default: the noise the estimator was trained with)")
    json_option(p)
    p.set_defaults(func=_cmd_eval_estimator)


def _cmd_eval_estimator(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.estimator import estimator_figure, evaluate_estimator
    from skillswitch.policies.estimator import load_estimator
    from skillswitch.tasks.sensors import sensor_config

    estimator = load_estimator(args.policy)
    sensors = sensor_config(args.sensor_noise or estimator.metadata["data"]["sensors"])
    experts = args.experts or str(Path(args.policy).parent)
    result = evaluate_estimator(estimator, experts, episodes=args.episodes, seed=args.seed, sensors=sensors)
    result["sensor_noise"] = args.sensor_noise or "the estimator's training sensors"
    if args.figure:
        result["figure"] = str(estimator_figure(estimator, experts, args.figure, sensors))
    if args.json:
        return print_result(result, True)
    print(f"{'gait':>10}  {'rmse vx vy vz':>20}  {'odometry rmse':>20}  {'max |error|':>20}")
    for gait, g in result["gaits"].items():
        print(f"{gait:>10}  " + "  ".join(" ".join(f"{v:6.3f}" for v in g[k]) for k in ("rmse", "odometry_rmse",
                                                                                       "max_abs_error")))
    return 0
