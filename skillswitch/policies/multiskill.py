"""The saved multi-skill policy: gating weights + the experts it composes, by hash.

A folder holds `gating.npz` (the gating network's `w0, b0, ...`, see
`composite.export_gating`) and `multiskill.json`:

    {"format": "skillswitch-multiskill/1",
     "experts": {"recovery": {"path": "../recovery",
                              "sha256": {"policy.npz": "...", "policy.json": "..."}}, ...},   EXPERTS order
     "weighting": "product", "x1": ..., "x2": ..., "gating_hidden": [256, 256], "goal_config": {...}, ...}

Expert paths are relative to the folder, so `policies/multiskill` composes
`policies/<skill>`; loading checks every file of an expert that decides what it
does (its weights, and the metadata that sets its clock, turn command and
observation) against the recorded hashes, so a retrained expert cannot
silently change a shipped composite.  Loading needs numpy only.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic
from skillswitch.policies.composite import compose_experts, composite_gaussian, expert_inputs, gating_inputs
from skillswitch.policies.mcp import WEIGHTINGS
from skillswitch.policies.gaussian import check_mlp
from skillswitch.policies.saved import SavedPolicy, check_compatible, load_policy, policy_files_sha256, read_format_json
from skillswitch.tasks.goal import (EXPERTS, FALL_TILT_DEG, GOAL_OBS, PERIODIC_EXPERTS, SWITCH_PATTERNS, GoalConfig,
                                    band_index, goal_config, goal_layout)

FORMAT = "skillswitch-multiskill/1"


def expert_hashes(experts: dict[str, SavedPolicy]) -> dict[str, dict[str, str]]:
    """Each expert's `policy_files_sha256`, by name."""
    return {name: policy_files_sha256(policy.path) for name, policy in experts.items()}


def load_experts(directory: str | os.PathLike) -> dict[str, SavedPolicy]:
    """The five experts `directory/<skill>` (e.g. `policies`), checked against their skills."""
    directory = Path(directory)
    experts = {}
    for name in EXPERTS:
        policy = load_policy(directory / name)
        check_compatible(policy, name)
        experts[name] = policy
    return experts


def expert_features(experts: dict[str, SavedPolicy]) -> dict[str, tuple[str, ...]]:
    """What the goal task must give the experts, from their policy files: `turning_experts`
    (periodic experts trained with a yaw-rate command), `speed_commanded_experts` (with a
    forward-speed command), `previous_action_experts` (experts that observe their previous
    action) and `desired_contact_experts` (periodic experts that observe their pattern's feet
    down), as GoalConfig fields (`tasks.goal.EXPERT_FEATURES`)."""
    return {"turning_experts": tuple(n for n in PERIODIC_EXPERTS if experts[n].yaw_rate_command_range is not None),
            "speed_commanded_experts": tuple(n for n in PERIODIC_EXPERTS if experts[n].speed_command_range is not None),
            "previous_action_experts": tuple(n for n in EXPERTS if experts[n].observes_previous_action),
            "desired_contact_experts": tuple(n for n in PERIODIC_EXPERTS if experts[n].observes_desired_contact)}


def expert_clocks(experts: dict[str, SavedPolicy]) -> dict:
    """`GoalConfig.clocks`: each periodic expert's phase clock as its policy.json records it."""
    out = {}
    for name in PERIODIC_EXPERTS:
        gait = experts[name].metadata.get("gait")
        if not gait:
            raise SkillswitchError(f"expert {name!r} at {experts[name].path} records no gait clock in its policy.json")
        out[name] = {"pattern": gait["pattern"], "period": float(gait["period_s"]), "duty": float(gait["duty"])}
    return out


class _ComposesExperts:
    """What both composites share: the five experts' weights and input slices, worked out once
    per policy (not on every step), and the squashed deterministic action."""
    experts: dict[str, SavedPolicy]

    @cached_property
    def expert_weights(self) -> list[dict[str, np.ndarray]]:
        return [self.experts[n].weights for n in EXPERTS]

    @cached_property
    def expert_inputs(self):
        return expert_inputs(**expert_features(self.experts))

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.tanh(self.gaussian(obs)[0])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)


@dataclass(frozen=True)
class MultiSkillPolicy(_ComposesExperts):
    gating: dict[str, np.ndarray]
    experts: dict[str, SavedPolicy]
    metadata: dict
    path: Path | None = None

    @property
    def weighting(self) -> str:
        return self.metadata.get("weighting", "product")

    @property
    def observes_thresholds(self) -> bool:
        """Whether the gating network reads the switch distances (`GoalConfig.observe_thresholds`)."""
        return bool(self.metadata.get("goal_config", {}).get("observe_thresholds", False))

    @cached_property
    def gating_input(self) -> tuple[int, ...]:
        return gating_inputs(**expert_features(self.experts), observe_thresholds=self.observes_thresholds)

    def gaussian(self, obs: np.ndarray):
        """(pre-tanh mean, log-std, expert weights) for goal-task observations."""
        return composite_gaussian(self.gating, self.expert_weights, obs, self.weighting, inputs=self.expert_inputs,
                                  gating_input=self.gating_input)


@dataclass(frozen=True)
class SwitchingPolicy(_ComposesExperts):
    """The paper's baseline: one single skill at a time, switched by rule.  Recovery while
    the trunk tilts past the fall angle, else the band's expert for the distance to the
    goal (near: d < x1, mid: x1 <= d < x2, far: d >= x2).  It has MultiSkillPolicy's
    interface (its weights are one-hot), so `evaluate_multiskill` scores both alike."""
    experts: dict[str, SavedPolicy]
    bands: tuple[str, str, str]     # the expert for near, mid and far
    metadata: dict                  # x1, x2 and goal_config, as a MultiSkillPolicy's
    path: Path | None = None
    weighting = "product"           # with one-hot weights the composite is the chosen expert exactly

    def gaussian(self, obs: np.ndarray):
        obs = np.asarray(obs, np.float32)
        distance = np.linalg.norm(obs[..., GOAL_OBS], axis=-1) * self.metadata["goal_config"]["goal_distance_max"]
        chosen = np.asarray([EXPERTS.index(n) for n in self.bands])[band_index(distance, self.metadata["x1"],
                                                                                self.metadata["x2"])]
        gravity = obs[..., goal_layout().slice("gravity_base")]
        tilted = gravity[..., 2] > -np.cos(np.deg2rad(FALL_TILT_DEG))   # gravity in the base frame: (0, 0, -1) upright
        chosen = np.where(tilted, EXPERTS.index("recovery"), chosen)
        weights = np.eye(len(EXPERTS), dtype=np.float32)[chosen]
        mean, log_std = compose_experts(self.expert_weights, obs, weights, self.weighting, inputs=self.expert_inputs)
        return mean, log_std, weights


def switching_policy(directory: str | os.PathLike, bands: tuple[str, ...] = SWITCH_PATTERNS, x1: float | None = None,
                     x2: float | None = None, turn_gain: float | None = None) -> SwitchingPolicy:
    """The rule-switched baseline over the experts `directory/<skill>` (e.g. `policies`);
    `x1`, `x2` and `turn_gain` are the goal task's (GoalConfig's defaults where None)."""
    if len(bands) != 3 or not set(bands) <= set(PERIODIC_EXPERTS):
        raise SkillswitchError(f"bands must name three experts (near, mid, far) among {', '.join(PERIODIC_EXPERTS)}, "
                               f"got {','.join(bands)}")
    given = {"x1": x1, "x2": x2, "turn_gain": turn_gain}
    goal = goal_config(**{k: v for k, v in given.items() if v is not None})   # checks 0 <= x1 < x2
    return SwitchingPolicy(load_experts(directory), tuple(bands),
                           {"x1": goal.x1, "x2": goal.x2,
                            "goal_config": {"goal_distance_max": goal.goal_distance_max, "turn_gain": goal.turn_gain}},
                           Path(directory))


def save_multiskill(directory: str | os.PathLike, gating: dict[str, np.ndarray], experts: dict[str, SavedPolicy],
                    metadata: dict) -> Path:
    """Write `gating.npz` and `multiskill.json` (experts by relative path and hash), each atomically."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    refs = {}
    for name in EXPERTS:
        expert_dir = Path(experts[name].path).resolve()
        refs[name] = {"path": os.path.relpath(expert_dir, directory.resolve()),
                      "sha256": policy_files_sha256(expert_dir)}
    save_npz_atomic(directory / "gating.npz", gating)
    write_text_atomic(directory / "multiskill.json", json.dumps({"format": FORMAT, **metadata, "experts": refs}, indent=2))
    return directory


def set_switch_distances(directory: str | os.PathLike, x1: float, x2: float, **metadata) -> None:
    """Give the composite in `directory` the switch distances (x1, x2) (and `metadata`), in place."""
    path = Path(directory) / "multiskill.json"
    meta = read_format_json(path, FORMAT, "multi-skill metadata", missing="multi-skill policy")
    if not (np.isfinite(x1) and np.isfinite(x2) and 0 <= x1 < x2):
        raise SkillswitchError(f"switch distances ({x1!r}, {x2!r}) need finite 0 <= x1 < x2")
    write_text_atomic(path, json.dumps({**meta, **metadata, "x1": float(x1), "x2": float(x2)}, indent=2))


def load_multiskill(path: str | os.PathLike) -> MultiSkillPolicy:
    """Load a multi-skill policy folder, checking its experts' hashes and the gating shapes."""
    directory = Path(path)
    json_path = directory / "multiskill.json"
    meta = read_format_json(json_path, FORMAT, "multi-skill metadata", missing="multi-skill policy")
    refs = meta.get("experts")
    if not isinstance(refs, dict) or sorted(refs) != sorted(EXPERTS):
        raise SkillswitchError(f"{json_path} must name the experts {', '.join(EXPERTS)}")
    if meta.get("weighting", "product") not in WEIGHTINGS:
        raise SkillswitchError(f"{json_path}: unknown weighting {meta.get('weighting')!r}; valid: {', '.join(WEIGHTINGS)}")
    experts = {}
    for name in EXPERTS:
        ref = refs[name]
        if not (isinstance(ref, dict) and isinstance(ref.get("path"), str) and isinstance(ref.get("sha256"), dict)):
            raise SkillswitchError(f"{json_path}: expert {name!r} needs a path and the sha256 of each of its files")
        expert_dir = directory / ref["path"]
        policy = load_policy(expert_dir)
        digests = policy_files_sha256(expert_dir)
        changed = [f for f, digest in digests.items() if digest != ref["sha256"].get(f)]
        if changed:
            raise SkillswitchError(f"expert {name!r} at {expert_dir} has changed since {json_path} was written "
                                   f"({', '.join(changed)}: sha256 differs)")
        experts[name] = policy
    for key in ("x1", "x2"):
        if meta.get(key) is not None and not (isinstance(meta[key], (int, float)) and np.isfinite(meta[key])):
            raise SkillswitchError(f"{json_path}: {key} = {meta[key]!r} is not a finite number")
    gating = load_npz(directory / "gating.npz")
    composite = MultiSkillPolicy(gating, experts, meta, directory)
    hidden = meta.get("gating_hidden")
    check_mlp(gating, len(composite.gating_input), len(EXPERTS), f"gating weights {directory / 'gating.npz'}",
              hidden=tuple(hidden) if isinstance(hidden, list) else None)
    return composite


def experts_goal_config(experts: dict[str, SavedPolicy], trained: dict | None = None, **overrides) -> GoalConfig:
    """The goal task that composes `experts`: `trained` settings, the experts' own clocks and
    features, then `overrides`."""
    return goal_config(**{**(trained or {}), "clocks": expert_clocks(experts), **expert_features(experts),
                          **overrides})


def trained_goal_config(policy: MultiSkillPolicy, **overrides) -> GoalConfig:
    """The goal task `policy` was trained on (its metadata's goal_config, defaults where absent),
    with the experts' own clocks and features and the policy's switch distances, then `overrides`."""
    thresholds = {k: policy.metadata[k] for k in ("x1", "x2") if policy.metadata.get(k) is not None}
    return experts_goal_config(policy.experts, policy.metadata.get("goal_config"), **{**thresholds, **overrides})
