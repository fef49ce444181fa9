"""The framework-free saved-policy format: `policy.npz` + `policy.json`.

`policy.npz` holds the actor's weights (see `skillswitch.policies.gaussian`);
`policy.json` says everything needed to run it on a robot without this
package's learner: the skill, the observation layout, the action mapping
(nominal pose + scale * action, clamped to the joint ranges), the gait clock,
the simulator settings, the full task config and the code version.  Loading
needs numpy only.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic
from skillswitch.policies.gaussian import check_mlp, numpy_actor_forward

FORMAT = "skillswitch-policy/1"
REQUIRED_KEYS = ("format", "skill", "obs_dim", "act_dim", "observation_layout", "action", "code_version")
# the files of a saved policy that decide what it does (config.yaml, eval.json, figures do not)
BEHAVIOUR_FILES = ("policy.npz", "policy.json")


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
    def speed_command_range(self) -> list | None:
        """The forward-speed-command range the expert was trained with (None: always its target speed)."""
        return (self.metadata.get("task_config") or {}).get("speed_command_range")

    @property
    def observes_previous_action(self) -> bool:
        """Whether the expert's observation ends with its previous action."""
        return bool((self.metadata.get("task_config") or {}).get("observe_previous_action", False))

    @property
    def observes_desired_contact(self) -> bool:
        """Whether the expert observes its gait pattern's feet down after its clock."""
        return bool((self.metadata.get("task_config") or {}).get("observe_desired_contact", False))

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


def _check_metadata(metadata: dict, json_path: Path) -> None:
    """Raise unless the fields loading and running a policy read have their types and agree."""
    from skillswitch.robot.constants import NUM_JOINTS
    from skillswitch.tasks.config import TASK_NAMES

    def bad(field: str, valid: str):
        return SkillswitchError(f"policy metadata {json_path}: {field} = {metadata.get(field)!r} is invalid; "
                                f"valid: {valid}")

    def count(x) -> bool:
        return isinstance(x, int) and not isinstance(x, bool) and x >= 1

    if metadata["skill"] not in TASK_NAMES:
        raise bad("skill", "one of " + ", ".join(TASK_NAMES))
    if not count(metadata["obs_dim"]):
        raise bad("obs_dim", "an integer >= 1")
    if metadata["act_dim"] != NUM_JOINTS or isinstance(metadata["act_dim"], bool):
        raise bad("act_dim", f"{NUM_JOINTS} (one target per joint)")
    layout = metadata["observation_layout"]
    if not (isinstance(layout, list) and all(isinstance(b, list) and len(b) == 2 and isinstance(b[0], str)
                                             and count(b[1]) for b in layout)):
        raise bad("observation_layout", "a list of [name, width >= 1] blocks")
    if sum(b[1] for b in layout) != metadata["obs_dim"]:
        raise SkillswitchError(f"policy metadata {json_path}: observation_layout spans {sum(b[1] for b in layout)} "
                               f"entries, obs_dim says {metadata['obs_dim']}")
    for field in ("task_config", "run_config", "gait"):
        if metadata.get(field) is not None and not isinstance(metadata[field], dict):
            raise bad(field, "an object or null")


def _recorded_hidden(metadata: dict) -> tuple[int, ...] | None:
    """The actor's hidden widths as the run config in the metadata records them (None: not recorded)."""
    hidden = ((metadata.get("run_config") or {}).get("sac") or {}).get("hidden")
    return tuple(hidden) if isinstance(hidden, list) else None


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
    _check_metadata(metadata, json_path)
    weights = load_npz(directory / "policy.npz")
    check_mlp(weights, metadata["obs_dim"], 2 * metadata["act_dim"], f"policy weights {directory / 'policy.npz'}",
              hidden=_recorded_hidden(metadata), scalars=("log_std_min", "log_std_max"))
    return SavedPolicy(weights, metadata, directory)


def policy_files_sha256(directory: str | os.PathLike) -> dict[str, str]:
    """sha256 of each of a saved policy's BEHAVIOUR_FILES, by file name."""
    return {name: hashlib.sha256((Path(directory) / name).read_bytes()).hexdigest() for name in BEHAVIOUR_FILES}


def trained_task_config(policy: SavedPolicy, **overrides):
    """The single-skill task `policy` was trained on (its metadata's task config), with `overrides`."""
    from skillswitch.tasks import task_config

    trained = {k: v for k, v in (policy.metadata.get("task_config") or {}).items() if k != "name"}
    return task_config(policy.skill, **{**trained, **overrides})


def check_compatible(policy: SavedPolicy, skill: str) -> None:
    """Raise when `policy` was trained for another skill, or records another observation
    layout than today's task gives for that skill with the policy's own options."""
    from skillswitch.tasks.layout import skill_layout

    if policy.skill != skill:
        raise SkillswitchError(f"policy {policy.path} was trained for {policy.skill!r}, not {skill!r}")
    layout = list(skill_layout(skill != "recovery", policy.yaw_rate_command_range is not None,
                               policy.observes_previous_action, policy.speed_command_range is not None,
                               policy.observes_desired_contact).blocks)
    saved = [tuple(x) for x in policy.metadata["observation_layout"]]
    if saved != [tuple(x) for x in layout]:
        raise SkillswitchError(f"policy {policy.path} expects observation layout {saved}, this task gives {layout}")
