"""The framework-free saved-policy format: `policy.npz` + `policy.json`.

`policy.npz` holds the actor's weights (see `skillswitch.policies.gaussian`);
`policy.json` says everything needed to run it on a robot without this
package's learner: the skill, the observation layout, the action mapping
(nominal pose + scale * action, clamped to the joint ranges), the gait clock,
the simulator settings, the full task config and the code version.  Loading
needs numpy only.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic
from skillswitch.policies.gaussian import numpy_actor_forward

FORMAT = "skillswitch-policy/1"
REQUIRED_KEYS = ("format", "skill", "obs_dim", "act_dim", "observation_layout", "action", "code_version")


@dataclass(frozen=True)
class SavedPolicy:
    weights: dict[str, np.ndarray]
    metadata: dict
    path: Path

    @property
    def skill(self) -> str:
        return self.metadata["skill"]

    @property
    def yaw_rate_command_range(self) -> list | None:
        """The turn-command range the expert was trained with (None: it only runs straight)."""
        return (self.metadata.get("task_config") or {}).get("yaw_rate_command_range")

    @property
    def observes_previous_action(self) -> bool:
        """Whether the expert's observation ends with its previous action."""
        return bool((self.metadata.get("task_config") or {}).get("observe_previous_action", False))

    def gaussian(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pre-tanh mean and log-std (for composition of experts)."""
        return numpy_actor_forward(self.weights, obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action tanh(mean) in [-1, 1]."""
        return np.tanh(self.gaussian(obs)[0])

    __call__ = act


def save_policy(directory: str | os.PathLike, weights: dict[str, np.ndarray], metadata: dict) -> Path:
    """Write `policy.npz` and `policy.json` into `directory`, each atomically."""
    directory = Path(directory)
    missing = [k for k in REQUIRED_KEYS if k != "format" and k not in metadata]
    if missing:
        raise SkillswitchError(f"policy metadata lacks {', '.join(missing)}")
    save_npz_atomic(directory / "policy.npz", weights)
    write_text_atomic(directory / "policy.json", json.dumps({"format": FORMAT, **metadata}, indent=2))
    return directory


def read_format_json(json_path: Path, fmt: str, what: str, missing: str | None = None) -> dict:
    """The JSON object at `json_path` whose "format" is `fmt`; one-line errors name `what`
    (and say `missing` when the file is absent)."""
    if not json_path.is_file():
        raise SkillswitchError(f"{missing or what} not found: {json_path}")
    try:
        metadata = json.loads(json_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise SkillswitchError(f"corrupt {what} {json_path}: {err}") from None
    if not isinstance(metadata, dict) or metadata.get("format") != fmt:
        raise SkillswitchError(f"{json_path} is not a {fmt} file")
    return metadata


def load_policy(path: str | os.PathLike) -> SavedPolicy:
    """Load a saved policy from its directory, its `policy.npz` or its `policy.json`."""
    path = Path(path)
    directory = path if path.is_dir() else path.parent
    if not path.exists():
        raise SkillswitchError(f"policy not found: {path}")
    json_path = directory / "policy.json"
    metadata = read_format_json(json_path, FORMAT, "policy metadata")
    missing = [k for k in REQUIRED_KEYS if k not in metadata]
    if missing:
        raise SkillswitchError(f"policy metadata {json_path} lacks {', '.join(missing)}")
    weights = load_npz(directory / "policy.npz")
    probe = np.zeros((1, metadata["obs_dim"]), np.float32)
    try:
        mean, log_std = numpy_actor_forward(weights, probe)
    except (KeyError, ValueError) as err:
        raise SkillswitchError(f"policy weights in {directory / 'policy.npz'} do not fit obs_dim "
                               f"{metadata['obs_dim']}: {err}") from None
    if mean.shape != (1, metadata["act_dim"]):
        raise SkillswitchError(f"policy weights give {mean.shape[1]} actions, metadata says {metadata['act_dim']}")
    return SavedPolicy(weights, metadata, directory)


def check_compatible(policy: SavedPolicy, skill: str) -> None:
    """Raise when `policy` was trained for another skill, or records another observation
    layout than today's task gives for that skill with the policy's own options."""
    from skillswitch.tasks import observation_layout

    if policy.skill != skill:
        raise SkillswitchError(f"policy {policy.path} was trained for {policy.skill!r}, not {skill!r}")
    layout = observation_layout(skill != "recovery", policy.yaw_rate_command_range is not None,
                                policy.observes_previous_action)
    saved = [tuple(x) for x in policy.metadata["observation_layout"]]
    if saved != [tuple(x) for x in layout]:
        raise SkillswitchError(f"policy {policy.path} expects observation layout {saved}, this task gives {layout}")
