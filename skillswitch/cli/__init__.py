"""`skillswitch ...`: the command line.

One module per command group (`train`, `evaluate`, `ship` with `report`, `search`, `pipeline`, `study`, `tools`),
each with `add_commands(sub)` and its commands' functions; this package only wires them.  `main` makes
the process-wide settings first (`skillswitch.runtime.configure`): building the parser imports the
configs, and with them numpy and MuJoCo.  Errors a user can cause (bad names, keys, values, files) are
`SkillswitchError` and print as one line.
"""
from __future__ import annotations

import argparse
import sys

from skillswitch import runtime
from skillswitch.cli.common import Parser

COMMAND_GROUPS = ("tools", "train", "evaluate", "ship", "search", "pipeline", "study")


def build_parser() -> argparse.ArgumentParser:
    """The whole command line, every group's commands in COMMAND_GROUPS order."""
    import importlib

    parser = Parser(prog="skillswitch", description="Multi-skill quadruped locomotion for a simulated Unitree A1.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in COMMAND_GROUPS:
        importlib.import_module(f"skillswitch.cli.{group}").add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from skillswitch.errors import SkillswitchError

    runtime.configure()
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SkillswitchError as err:
        print(f"skillswitch: error: {err}", file=sys.stderr)
        return 2


__all__ = ["build_parser", "main"]
