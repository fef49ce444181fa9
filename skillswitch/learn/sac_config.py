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

MATMUL_DTYPES = ("float32", "bfloat16")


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
    `matmul_dtype="bfloat16"` runs the learner's hidden-layer products in
    bfloat16 with float32 sums (parameters, optimizer state, first layers and
    acting stay float32); it learns Pendulum as float32 does, but at 256x256 and
    batch 128 the products are too small for AMX to pay (`skillswitch bench
    learner`: 0.95x float32 on the 2-core reference machine), and other CPUs may
    lack fast (or any) XLA kernels for it, so float32 is the default.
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
    n_step: int = field(1, "rewards summed into each Bellman target (n-step returns; 1: the paper's SAC)",
                        lambda x: integer(1)(x) and x <= 20, "an integer in [1, 20]")
    policy_delay: int = field(1, "critic updates per actor and temperature update (TD3's delay; 1: every update)",
                              lambda x: integer(1)(x) and x <= 10, "an integer in [1, 10]")
    # Ours: an actor warm-started beside fresh critics (a shipped composite's gating network) would
    # follow random Q gradients until the critics have learned; they learn alone first.
    actor_start: int = field(0, "SAC updates before the first actor and temperature update (the critics learn "
                             "alone first)", integer(0), "an integer >= 0")
    critic_layernorm: bool = field(False, "LayerNorm in the critics (fast, stable SAC at small budgets)", boolean, "true or false")
    # CrossQ (Bhatt et al., ICLR 2024): batch-renormalised critics that see (s, a) and (s', a') in one
    # batch, so their statistics cover both and no target network is needed; `tau` is then unused.
    crossq: bool = field(False, "CrossQ critics: batch renormalization, one joint forward pass of (s, a) and "
                         "(s', a'), no target networks (tau unused)", boolean, "true or false")
    critic_hidden: tuple[int, ...] | None = field(None, "hidden widths of the critics (None: `hidden`)",
                                                  lambda x: x is None or _is_hidden(x),
                                                  "None or a non-empty list of positive integers")
    adam_b1: float = field(0.9, "Adam's first-moment decay for every optimizer (CrossQ uses 0.5)",
                           *_number(0.0, 1.0, hi_open=True))
    batch_renorm_momentum: float = field(0.99, "running-statistics decay of the CrossQ critics' batch renormalization",
                                         *_number(0.0, 1.0, lo_open=True, hi_open=True))
    batch_renorm_warmup: int = field(100_000, "SAC updates during which the CrossQ critics' batch renormalization is "
                                     "plain batch normalization (then its corrections are clipped to r 3, d 5)",
                                     integer(0), "an integer >= 0")
    log_std_min: float = field(-5.0, "lower clip of the actor's log-std", *_number(-20.0, 5.0))
    log_std_max: float = field(2.0, "upper clip of the actor's log-std (> log_std_min)", *_number(-20.0, 5.0))
    matmul_dtype: str = field("float32", "hidden-layer matmul precision: " + " or ".join(MATMUL_DTYPES),
                              lambda x: x in MATMUL_DTYPES, "one of " + ", ".join(MATMUL_DTYPES))

    def __post_init__(self) -> None:
        validate(self)
        if not self.log_std_max > self.log_std_min:
            raise SkillswitchError(f"SACConfig.log_std_max = {self.log_std_max!r} must exceed log_std_min = {self.log_std_min!r}")
        if self.crossq and self.critic_layernorm:
            raise SkillswitchError("SACConfig.crossq and critic_layernorm exclude each other: CrossQ critics are "
                                   "batch-renormalised")
        # YAML gives lists; a tuple keeps the config hashable (it is a jit static).
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if self.critic_hidden is not None:
            object.__setattr__(self, "critic_hidden", tuple(int(h) for h in self.critic_hidden))

    @property
    def critic_widths(self) -> tuple[int, ...]:
        """The critics' hidden widths."""
        return self.hidden if self.critic_hidden is None else self.critic_hidden

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SACConfig:
        """Build a config from a mapping (e.g. a YAML section); unknown keys raise."""
        return build(cls, values)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain Python values (JSON-serialisable)."""
        return to_dict(self)
