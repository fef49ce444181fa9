"""SAC's hyperparameters as a config class, apart from the learner so that reading a run
config or printing `--help` needs no JAX."""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from skillswitch.config import boolean, build, field, integer, interval, number_in, to_dict, validate
from skillswitch.errors import SkillswitchError


def _is_hidden(x: Any) -> bool:
    return (isinstance(x, (list, tuple)) and len(x) > 0
            and all(isinstance(h, (int, np.integer)) and not isinstance(h, bool) and h >= 1 for h in x))


def _number(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> tuple:
    """(check, valid) for a field confined to an interval."""
    return number_in(lo, hi, lo_open, hi_open), interval(lo, hi, lo_open, hi_open)


@dataclasses.dataclass(frozen=True)
class SACConfig:
    """SAC hyperparameters; the defaults are the paper's (gait skills).

    Recovery uses `gamma=0.995`. `target_entropy=None` means `-act_dim`.
    """

    hidden: tuple[int, ...] = field((256, 256), "hidden widths of the actor and the critics", _is_hidden,
                                    "a non-empty list of positive integers")
    batch_size: int = field(128, "transitions per update", integer(1), "an integer >= 1")
    lr: float = field(3e-4, "AdamW learning rate (actor, critics, temperature)", *_number(0.0, 1.0, lo_open=True))
    weight_decay: float = field(1e-6, "AdamW weight decay", *_number(0.0, 1.0, hi_open=True))
    tau: float = field(0.001, "soft target update rate", *_number(0.0, 1.0, lo_open=True))
    gamma: float = field(0.955, "discount (paper: 0.955 gaits, 0.995 recovery)", *_number(0.0, 1.0, hi_open=True))
    init_alpha: float = field(1.0, "initial entropy temperature", *_number(0.0, math.inf, lo_open=True, hi_open=True))
    target_entropy: float | None = field(None, "entropy target of the temperature tuning (None: -act_dim)",
                                         lambda x: x is None or number_in(-math.inf, math.inf, True, True)(x),
                                         "None or a finite number")
    policy_delay: int = field(1, "critic updates per actor and temperature update (TD3's delay; 1: every update)",
                              lambda x: integer(1)(x) and x <= 10, "an integer in [1, 10]")
    critic_layernorm: bool = field(False, "LayerNorm in the critics (fast, stable SAC at small budgets)", boolean, "true or false")
    log_std_min: float = field(-5.0, "lower clip of the actor's log-std", *_number(-20.0, 5.0))
    log_std_max: float = field(2.0, "upper clip of the actor's log-std (> log_std_min)", *_number(-20.0, 5.0))

    def __post_init__(self) -> None:
        validate(self)
        if not self.log_std_max > self.log_std_min:
            raise SkillswitchError(f"SACConfig.log_std_max = {self.log_std_max!r} must exceed log_std_min = {self.log_std_min!r}")
        # YAML gives lists; a tuple keeps the config hashable (it is a jit static).
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SACConfig:
        """Build a config from a mapping (e.g. a YAML section); unknown keys raise.  Options that were
        removed are accepted at the value they always had (shipped policies' configs name them)."""
        return build(cls, _without_removed_options(values))

    def to_dict(self) -> dict[str, Any]:
        """The config as plain Python values (JSON-serialisable)."""
        return to_dict(self)


# Options no recipe used, removed; their one accepted value is the only one they ever took in a shipped run.
REMOVED_OPTIONS = {"n_step": 1, "actor_start": 0, "crossq": False, "critic_hidden": None, "adam_b1": 0.9,
                   "batch_renorm_momentum": 0.99, "batch_renorm_warmup": 100_000, "matmul_dtype": "float32"}


def _without_removed_options(values: Mapping[str, Any]) -> dict[str, Any]:
    """`values` less the removed options, each of which must have its old default."""
    for key in REMOVED_OPTIONS.keys() & values.keys():
        if values[key] != REMOVED_OPTIONS[key]:
            raise SkillswitchError(f"sac.{key} was removed (no recipe used it); only its old default "
                                   f"{REMOVED_OPTIONS[key]!r} is accepted, got {values[key]!r}")
    return {k: v for k, v in values.items() if k not in REMOVED_OPTIONS}
