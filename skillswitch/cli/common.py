"""What the command groups share: the parser class, option types, shared options, result printing.

Imports nothing of numpy, MuJoCo or JAX at module level: `cli.main` imports this before it makes the
process-wide settings those read when first imported (`skillswitch.runtime`)."""
from __future__ import annotations

import argparse
import math
import textwrap
from pathlib import Path

RUNS = Path("runs")   # where runs go by default (git-ignored)


class Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line (the usage itself is one `--help` away)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        namespace, extra = super().parse_known_args(args, namespace)
        if not hasattr(namespace, "command_prog"):   # the innermost command's (parsed first): its error names it
            namespace.command_prog = self.prog
        return namespace, extra

    def parse_args(self, args=None, namespace=None):
        namespace, extra = self.parse_known_args(args, namespace)
        if extra:   # an option of another command, e.g. eval multiskill's --x1 given to eval trot
            prog = namespace.command_prog
            self.exit(2, f"{prog}: error: unrecognized arguments: {' '.join(extra)} (see {prog} --help)\n")
        return namespace


def add_command(sub, name: str, help: str, *texts: str, epilog: str | None = None) -> argparse.ArgumentParser:
    """A subcommand `name`: `help` in its parent's list, `texts` its description's paragraphs (default:
    `help`), `epilog` printed after its options as written."""
    return sub.add_parser(name, help=help, description=paragraphs(*(texts or (help,))), epilog=epilog,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def subcommands(parser: argparse.ArgumentParser, dest: str, metavar: str, required: bool = True):
    """The subcommands of `parser`, their name in `args.<dest>` (`required`: `parser` does nothing alone)."""
    return parser.add_subparsers(dest=dest, required=required, metavar=metavar, parser_class=Parser)


def integer(minimum: int):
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


def number(lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False):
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


def size(text: str) -> tuple[int, int]:
    """argparse type: WIDTHxHEIGHT in pixels, each 16 to 1920."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}") from None
    if not (16 <= width <= 1920 and 16 <= height <= 1920):
        raise argparse.ArgumentTypeError(f"width and height must lie in [16, 1920], got {text}")
    return width, height


def config_option(parser: argparse.ArgumentParser, cls: type, name: str, override: str = "", note: str = "",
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


def objective_option(parser: argparse.ArgumentParser) -> None:
    """--objective NAME: one of `tasks.objectives`, by default the one the composite was searched for."""
    from skillswitch.tasks.objectives import OBJECTIVES

    parser.add_argument("--objective", choices=tuple(OBJECTIVES), metavar="NAME",
                        help="what each episode scores (default: the objective the policy's multiskill.json names, "
                             "else r_g): " + ", ".join(OBJECTIVES))


def json_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object (default: a table)")


def quiet_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def paragraphs(*texts: str) -> str:
    """Help text paragraphs wrapped to the terminal-friendly width (for RawDescriptionHelpFormatter)."""
    return "\n".join(textwrap.fill(t, 100, subsequent_indent="  ", break_on_hyphens=False) for t in texts)


def print_result(result: dict, as_json: bool) -> int:
    from skillswitch import jsonio

    if as_json:
        print(jsonio.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>24}: {value}")
    return 0
