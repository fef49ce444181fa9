"""Validated, frozen configs built from dicts, YAML files and keyword overrides.

Every config is a frozen dataclass whose fields carry a `help` text and a
validity check in their metadata; `build(cls, mapping)` rejects unknown keys
(naming the valid ones) and out-of-range values with one `SkillswitchError`.
"""
from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any, Callable, Mapping, TypeVar

import yaml

from skillswitch.errors import SkillswitchError

T = TypeVar("T")


def field(default: Any, help: str, check: Callable[[Any], bool] | None = None, valid: str = "") -> Any:
    """A dataclass field with documentation and a validity check (`valid` says what is valid)."""
    meta = {"help": help, "check": check, "valid": valid}
    if isinstance(default, (dict, list)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def finite_number(x) -> bool:
    """Check: a real number, not NaN or infinite, not a bool."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def positive(x) -> bool:
    return finite_number(x) and x > 0


def non_negative(x) -> bool:
    return finite_number(x) and x >= 0


def integer(minimum: int) -> Callable[[Any], bool]:
    """Check: an int (not a bool) of at least `minimum`."""
    return lambda x: isinstance(x, int) and not isinstance(x, bool) and x >= minimum


def number_in(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> Callable[[Any], bool]:
    """Check: a real number in the interval [lo, hi], each end open if asked (not NaN, not a bool)."""
    def check(x) -> bool:
        return (isinstance(x, (int, float)) and not isinstance(x, bool) and x == x
                and (lo < x if lo_open else lo <= x) and (x < hi if hi_open else x <= hi))
    return check


def interval(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> str:
    """`number_in`'s interval as text, e.g. (0, 1]."""
    return f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


# Pushes beyond this are no longer a disturbance but a throw (8 times the A1's weight for 0.1 s
# gives it 8 m/s), and from about 1e5 N MuJoCo's integration becomes unstable.
PUSH_FORCE_MAX_N = 1000.0


def boolean(x) -> bool:
    return isinstance(x, bool)


def optional_text(x) -> bool:
    """Check: None or a non-empty string (e.g. an optional path)."""
    return x is None or (isinstance(x, str) and x != "")


def positive_triple(x) -> bool:
    """Check: a tuple of three values > 0 (a per-leg abduction, hip, knee setting)."""
    return isinstance(x, tuple) and len(x) == 3 and all(positive(v) for v in x)


def validate(config) -> None:
    """Raise SkillswitchError naming the first field whose value is out of range."""
    for f in dataclasses.fields(config):
        check = f.metadata.get("check")
        value = getattr(config, f.name)
        try:
            ok = check is None or bool(check(value))
        except (TypeError, ValueError):   # e.g. a string where a number belongs
            ok = False
        if not ok:
            raise SkillswitchError(
                f"{type(config).__name__}.{f.name} = {value!r} is out of range; valid: {f.metadata['valid']}"
            )


def build(cls: type[T], mapping: Mapping[str, Any] | None = None, base: T | None = None) -> T:
    """`cls` from `mapping`, on top of `base` (or the class defaults)."""
    mapping = dict(mapping or {})
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(mapping) - set(names))
    if unknown:
        raise SkillswitchError(
            f"unknown {cls.__name__} key(s) {', '.join(map(repr, unknown))}; valid keys: {', '.join(names)}"
        )
    values = dataclasses.asdict(base) if base is not None else {}
    types = {f.name: f.type for f in dataclasses.fields(cls)}
    for name, value in mapping.items():
        if isinstance(value, list):
            value = tuple(value)
        if types[name] == "int" and isinstance(value, float) and value.is_integer():
            value = int(value)   # `steps: 1e6` as YAML writes it
        values[name] = value
    return cls(**values)


def to_dict(config) -> dict[str, Any]:
    """Plain-Python form for YAML/JSON: tuples become lists."""
    def plain(v):
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v
    return {k: plain(v) for k, v in dataclasses.asdict(config).items()}


class _ConfigLoader(yaml.SafeLoader):
    """PyYAML's safe loader, reading `3e-4` and `1e6` as numbers.

    PyYAML follows YAML 1.1, whose floats need a dot (`3.0e-4`), so `lr: 3e-4`, as
    papers and our own comments write it, would arrive as the string "3e-4"."""


_ConfigLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def parse_yaml(text: str, source: str) -> Any:
    """`text` parsed as YAML; a syntax error names `source`, the line and the column."""
    try:
        return yaml.load(text, Loader=_ConfigLoader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise SkillswitchError(f"{source} is not valid YAML{where}: {problem}") from None


EXTENDS = "extends"   # a config file's key naming the file it builds on
# The recipes that install with the package: `skillswitch/configs/SKILL.yaml`, `multiskill.yaml`, `pipeline.yaml`.
RECIPES = Path(__file__).resolve().parent / "configs"
# (section, key) of the run config values that name a file or run: like `extends`, each is relative to
# the file that names it, so a recipe means the same from any working directory and once installed.
PATH_KEYS = (("train", "init_from"), ("task", "estimator"), ("goal", "estimator"))


def recipe(name: str) -> Path:
    """The installed recipe `name` (`trot`, `multiskill`, `pipeline`, ...): RECIPES/name.yaml."""
    return RECIPES / f"{name}.yaml"


def _paths_resolved(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """`data` with each relative PATH_KEYS value made relative to `folder` (the file's own)."""
    for section, key in PATH_KEYS:
        value = (data.get(section) or {}).get(key) if isinstance(data.get(section), Mapping) else None
        if isinstance(value, str) and value and not Path(value).expanduser().is_absolute():
            data = {**data, section: {**data[section], key: str(folder / value)}}
    return data


def merged(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """`override` on top of `base`, mappings merged key by key (a section's keys, a weights table's terms)."""
    out = dict(base)
    for key, value in override.items():
        out[key] = merged(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), Mapping) else value
    return out


def load_yaml(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A YAML mapping from `path`, with a one-line error when missing or malformed.

    `extends: OTHER.yaml` (relative to this file) builds on another config file: this file's
    keys override it, mappings key by key, so a variant states only what it changes."""
    path = Path(path)
    if not path.is_file():
        raise SkillswitchError(f"config file {str(path)!r} does not exist"
                               + (f" (extended by {str(_chain[-1])!r})" if _chain else ""))
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise SkillswitchError(f"config file {str(path)!r} cannot be read: {err}") from None
    data = parse_yaml(text, f"config file {str(path)!r}")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SkillswitchError(f"config file {str(path)!r} must hold a mapping of keys to values")
    data = _paths_resolved(data, path.parent)
    if EXTENDS not in data:
        return data
    base = data.pop(EXTENDS)
    if not isinstance(base, str) or not base:
        raise SkillswitchError(f"config file {str(path)!r}: {EXTENDS} must name a YAML file, got {base!r}")
    base_path = path.parent / base
    if base_path.resolve() in {p.resolve() for p in (*_chain, path)}:
        raise SkillswitchError(f"config file {str(path)!r}: {EXTENDS} {base!r} makes a cycle")
    return merged(load_yaml(base_path, (*_chain, path)), data)


def load_run_file(path: str | Path | None, sections: tuple[str, ...], keys: tuple[str, ...] = (),
                  steps: int | None = None, seed: int | None = None) -> dict[str, Any]:
    """A run config file (sections of config fields, plus top-level `keys`) as a dict whose every
    section is a mapping (empty where absent), with the command line's `steps` and `seed`
    put into its train section: what both trainers' run configs are built from."""
    data = load_yaml(path) if path is not None else {}
    unknown = sorted(set(data) - set(sections) - set(keys))
    if unknown:
        raise SkillswitchError(f"unknown run config section(s) {', '.join(map(repr, unknown))} in {path}; "
                               f"valid: {', '.join((*keys, *sections))}")
    for section in sections:
        if not isinstance(data.get(section, {}), dict):
            raise SkillswitchError(f"config section {section!r} in {path} must be a mapping")
        data[section] = dict(data.get(section) or {})
    data["train"].update({k: v for k, v in (("steps", steps), ("seed", seed)) if v is not None})
    return data


def describe(cls) -> str:
    """One line per field: name, default and help; for `--help` texts and docs."""
    lines = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        lines.append(f"  {f.name} (default {default!r}): {f.metadata.get('help', '')}")
    return "\n".join(lines)
