"""`skillswitch ...`: the command line.

Each subcommand lives in the module that owns it; this file only wires them.
Errors a user can cause (bad names, keys, values, files) are `SkillswitchError`
and print as one line.
"""
from __future__ import annotations

import argparse
import json
import sys

from skillswitch.errors import SkillswitchError


def _cmd_info(args: argparse.Namespace) -> int:
    from skillswitch.robot.facts import model_facts

    facts = model_facts()
    if args.json:
        print(json.dumps(facts, indent=2))
    else:
        for key, value in facts.items():
            print(f"{key:>20}: {value}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        from skillswitch.bench.env import bench_env

        result = bench_env(task=args.task, seconds=args.seconds, repeats=args.repeats)
    else:
        from skillswitch.bench.learner import bench_learner

        result = bench_learner(seconds=args.seconds, repeats=args.repeats)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>20}: {value}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="skillswitch",
        description="Multi-skill quadruped locomotion for a simulated Unitree A1.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    info = sub.add_parser("info", help="print the robot model's facts (mass, joints, standing height, rates)")
    info.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    info.set_defaults(func=_cmd_info)

    bench = sub.add_parser("bench", help="measure throughput (env: our env vs raw MuJoCo; learner: our SAC vs SB3)")
    bench.add_argument("what", choices=["env", "learner"], help="what to benchmark")
    bench.add_argument("--task", default="trot", help="env bench: the task whose env is timed (default: trot)")
    bench.add_argument("--seconds", type=float, default=3.0, help="time per measurement, seconds (default: 3)")
    bench.add_argument("--repeats", type=int, default=3, help="interleaved repeats; the median is reported (default: 3)")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SkillswitchError as err:
        print(f"skillswitch: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
