"""`skillswitch info`, `bench`, `energetics`, `play`, `export`: the robot, the code's speed, and the policies
looked at, steered and exported."""
from __future__ import annotations

import argparse
from pathlib import Path

from skillswitch.cli.common import (add_command, integer, json_option, number, paragraphs, print_result,
                                    quiet_option, size, subcommands)
from skillswitch.errors import SkillswitchError


def add_commands(sub) -> None:
    add_info(sub)
    add_bench(sub)
    add_energetics(sub)
    add_play(sub)
    add_export(sub)


def add_info(sub) -> None:
    """`skillswitch info` and its options."""
    info = add_command(sub, "info", "print the robot model's facts (mass, joints, standing height, rates)")
    json_option(info)
    info.set_defaults(func=_cmd_info)


def _cmd_info(args: argparse.Namespace) -> int:
    from skillswitch.robot.facts import model_facts

    return print_result(model_facts(), args.json)


def add_bench(sub) -> None:
    """`skillswitch bench env`, `bench learner` and `bench composite`, and their options."""
    bench = add_command(sub, "bench", "measure throughput (env: our env vs raw MuJoCo; learner: our SAC vs SB3; "
                        "composite: the composite's update with and without its experts' outputs kept)")
    what = subcommands(bench, "what", "WHAT")
    env = add_command(what, "env", "env steps per second of our env against raw MuJoCo's, at batch 1 and 8",
                      "Env steps per second of our env against raw MuJoCo stepping the same model, at batch 1 and 8, "
                      "interleaved.")
    env.add_argument("--task", default="trot", help="the task whose env is timed (default: trot)")
    learner = add_command(what, "learner", "SAC updates per second of our learner against Stable-Baselines3's",
                          "SAC updates per second of our JAX learner, at the shipped recipes' matmul dtype, against "
                          "Stable-Baselines3's on the same network.")
    composite = add_command(what, "composite", "the composite's SAC updates per second, its experts' outputs taken "
                            "from the replay buffer against run on every batch",
                            "SAC updates per second of the composite (the gating network over frozen experts, the "
                            "multiskill-command recipe's networks and batch): with each transition's experts' Gaussians "
                            "taken from the batch, as training does, against running the five experts on every sampled "
                            "batch; the same update either way. With XLA's FLOPs per update.")
    composite.add_argument("--experts", default="policies",
                           help="folder holding recovery/, trot/, pace/, bound/, gallop/ (default: policies)")
    for parser in (env, learner, composite):
        parser.add_argument("--seconds", type=number(0.0, lo_open=True), default=3.0,
                            help="time per measurement, seconds (default: 3)")
        parser.add_argument("--repeats", type=integer(1), default=3,
                            help="interleaved repeats; the median is reported (default: 3)")
        json_option(parser)
        parser.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        from skillswitch.bench.env import bench_env

        result = bench_env(task=args.task, seconds=args.seconds, repeats=args.repeats)
    elif args.what == "learner":
        from skillswitch.bench.learner import bench_learner

        result = bench_learner(seconds=args.seconds, repeats=args.repeats)
    else:
        from skillswitch.bench.learner import bench_composite

        result = bench_composite(experts=args.experts, seconds=args.seconds, repeats=args.repeats)
    return print_result(result, args.json)


def add_energetics(sub) -> None:
    """`skillswitch energetics` and its options."""
    energy = add_command(
        sub, "energetics", "each gait's cost of transport against speed, and the composite's speed at its switches",
        "Deterministic episodes of each gait expert (half calm, half under 50 N pushes), cut into 1 s windows: "
        "per window the speed and the mechanical cost of transport (joint work / (m g path)); per 0.1 m/s bin the "
        "median. Where two gaits' curves cross is where an energy-minimising animal would switch (Hoyt and Taylor "
        "1981). With a composite in POLICY/multiskill, also its forward speed against the distance to the goal, "
        "so its switch distances read as speeds.")
    energy.add_argument("--policy", required=True, help="folder holding trot/, pace/, bound/, gallop/ (and multiskill/)")
    energy.add_argument("--episodes", type=integer(2), default=10, help="episodes per gait and for the composite (default: 10)")
    energy.add_argument("--seed", type=integer(0), default=1_000_000, help="episode seed (default: 1000000)")
    energy.add_argument("--out", default="energetics", help="folder for energetics.json and energetics.png (default: energetics)")
    json_option(energy)
    quiet_option(energy)
    energy.set_defaults(func=_cmd_energetics)


def _cmd_energetics(args: argparse.Namespace) -> int:
    from skillswitch import jsonio
    from skillswitch.evaluate.energetics import energetics, energetics_figure
    from skillswitch.npzio import write_text_atomic

    result, windows = energetics(args.policy, args.episodes, args.seed, progress_bar=not args.quiet)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "energetics.json", jsonio.dumps(result, indent=1) + "\n")
    energetics_figure(result, windows, out / "energetics.png")
    if args.json:
        return print_result(result, True)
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


def add_play(sub) -> None:
    """`skillswitch play` and its options."""
    play = add_command(
        sub, "play", "steer the composite: move its goal with the arrow keys in the MuJoCo viewer, "
        "or film a scripted session headless",
        "One robot runs the composite towards a goal held a set distance away in a set compass "
        "direction (a red ball). Up / down: the goal 1 m further / nearer (0 to 15 m; the gait "
        "follows the distance band: trot near, bound in the middle, gallop far; at 0 m it "
        "stands); left / right: the direction 30 deg to the left / right.",
        "Without --record it opens the MuJoCo viewer (needs a display) and runs in real time "
        "until the window closes or --seconds pass. With --record FILE.mp4 it runs headless, "
        "pressing --script's keys.",
        epilog=paragraphs("script file: one press a line, 'TIME_S KEY' (KEY: up, down, left, right), "
        "'#' starts a comment; e.g. '2.0 up' presses up at 2 s."))
    play.add_argument("--policy", required=True, help="the composite's folder (gating.npz, multiskill.json), e.g. "
                                                      "policies/multiskill")
    play.add_argument("--script", help="key presses at given times (see below); in the viewer too, beside your own")
    play.add_argument("--record", metavar="FILE.mp4", help="run headless and film the run to this MP4")
    play.add_argument("--seconds", type=number(0.0, lo_open=True), metavar="S",
                      help="how long to run (default: viewer, until closed; headless, 3 s after the last press)")
    play.add_argument("--size", type=size, default=(640, 480), metavar="WxH",
                      help="--record's frame size in pixels (default: 640x480)")
    play.add_argument("--quiet", action="store_true", help="no progress bars")
    play.set_defaults(func=_cmd_play)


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
    return print_result({"seconds": len(log.leader) * DT, "record": args.record, "leading_fraction": leaders,
                          "mean_forward_speed": float(sum(log.forward_speed) / max(len(log.forward_speed), 1))}, True)


def add_export(sub) -> None:
    """`skillswitch export` and its options."""
    from skillswitch.policies.onnx_export import FORMATS

    exp = add_command(
        sub, "export", "write a saved expert, composite or velocity estimator as one ONNX graph",
        "An expert (policy.json): obs -> action, mean, log_std. A composite (multiskill.json): one "
        "graph of the gating network, the five experts and their MCP product: obs -> action, mean, "
        "log_std, weights. An estimator (estimator.json): x -> velocity. The model's metadata_props "
        "hold the observation layout, action scale, nominal pose, control rate and expert hashes "
        "(JSON values). Needs the onnx package (pip install 'skillswitch[export]').")
    exp.add_argument("--policy", required=True, help="the folder of the expert, composite or estimator")
    exp.add_argument("--format", choices=FORMATS, default="onnx", help="output format (default: onnx)")
    exp.add_argument("--out", metavar="FILE", help="output file (default: POLICY/policy.onnx, multiskill.onnx or "
                                                   "estimator.onnx)")
    exp.set_defaults(func=_cmd_export)


def _cmd_export(args: argparse.Namespace) -> int:
    from skillswitch.policies.onnx_export import export

    print(export(args.policy, args.format, args.out))
    return 0
