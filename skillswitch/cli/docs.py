"""docs/cli.md, the command reference, generated from the parser: `python -m skillswitch.cli.docs > docs/cli.md`.

A section per command: its usage line, its description and a table of its arguments; tests/test_cli.py
fails when docs/cli.md differs from what this prints."""
from __future__ import annotations

import argparse
import re
import sys

WIDTH = 100   # of the usage lines, whatever the terminal's


def commands(parser: argparse.ArgumentParser, help_text: str = ""):
    """(parser, its help in its parent's list) of `parser` and every command under it, depth first."""
    yield parser, help_text
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help for choice in action._choices_actions}
            for name, sub in action.choices.items():
                yield from commands(sub, helps.get(name) or "")


def arguments(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The arguments a command documents: every one but --help and its subcommands' list."""
    return [a for a in parser._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]


def _description(parser: argparse.ArgumentParser, help_text: str) -> list[str]:
    """The description's paragraphs, unwrapped (`cli.common.paragraphs` indents a paragraph's later lines)."""
    out: list[str] = []
    for line in (parser.description or help_text).splitlines():
        if line.startswith("  ") and out:
            out[-1] += " " + line.strip()
        elif line.strip():
            out.append(line.strip())
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def section(parser: argparse.ArgumentParser, help_text: str, prog: str | None = None) -> str:
    """The command's section: its usage line, description and arguments (`prog`: its name, default the parser's)."""
    prog = prog or parser.prog
    formatter = argparse.HelpFormatter(prog, width=WIDTH)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    lines = [f"## {prog}", "", "```", formatter.format_help().strip(), "```", "",
             *("\n\n".join(_description(parser, help_text)).splitlines()), ""]
    rows = arguments(parser)
    if rows:
        lines += ["| argument | what it does |", "| --- | --- |"]
        lines += [f"| `{_cell(formatter._format_action_invocation(a))}` | {_cell(a.help or '')} |" for a in rows]
        lines.append("")
    return "\n".join(lines)


def sections(parser: argparse.ArgumentParser) -> list[str]:
    """Every command's section, the commands for each skill (`eval trot`, `eval pace`, ...) written once
    as `eval SKILL` where they differ only in the skill's name."""
    from skillswitch.tasks.config import TASK_NAMES

    out: list[str] = []
    skills: list[str] = []
    last = None
    for command, help_text in commands(parser):
        parent, _, name = command.prog.rpartition(" ")
        generic = re.sub(rf"\b{name}\b", "SKILL", section(command, help_text, f"{parent} SKILL")) \
            if name in TASK_NAMES else None
        if generic is not None and generic == last:
            skills.append(name)
            heading, rest = generic.split("\n", 1)
            out[-1] = f"{heading}\n\nSKILL: {', '.join(skills)}.\n{rest}"
            continue
        out.append(section(command, help_text))
        skills, last = [name], generic
    return out


def cli_reference() -> str:
    """The whole of docs/cli.md."""
    from skillswitch.cli import build_parser

    parts = ["# skillswitch command reference", "",
             "Generated from the parser by `python -m skillswitch.cli.docs > docs/cli.md` (tests/test_cli.py checks "
             "it is current).  `skillswitch COMMAND --help` says the same, and for the trainers, the pipeline and "
             "discover-thresholds lists their config file keys too.", ""]
    parts += sections(build_parser())
    return "\n".join(parts).rstrip() + "\n"


def main() -> int:
    from skillswitch import runtime

    runtime.configure()
    sys.stdout.write(cli_reference())
    return 0


if __name__ == "__main__":
    sys.exit(main())
