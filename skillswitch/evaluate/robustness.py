"""`skillswitch robustness`: shipped policies under each deployment condition alone, then all together.

Each condition (CONDITIONS) is one `tasks.deployment.DeploymentConfig` at a stated magnitude
(the ones that broke the shipped set in issue 36), or the estimated velocity through the
default sensor noise; the last is every one at once, the recipes' `deploy` ranges.  Every
condition runs the same deterministic episodes (the deployment draws have a stream of their
own), so the rows differ only by the condition.  The evaluations are `skillswitch eval`'s:
falls, contact match and forward speed per expert (get-up success for recovery), goal reach,
goals ahead reached and falls for the composite.
"""
from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass
from pathlib import Path

from skillswitch.errors import SkillswitchError
from skillswitch.tasks.deployment import DEPLOY, NOMINAL, DeploymentConfig, deployment_changes
from skillswitch.tasks.goal import EXPERTS

DEFAULT_SEED = 6_000_000   # no training run nor other evaluation uses it (report page: 3000000, seed study: 4000000)
EXPERT_METRICS = ("fall_rate", "contact_match", "mean_forward_speed", "speed_target", "recovery_success_rate")
COMPOSITE_METRICS = ("goal_reach_rate", "goal_reach_rate_front", "fall_rate", "falls")


@dataclass(frozen=True)
class Condition:
    name: str
    label: str                          # what it is, with its magnitude
    deployment: DeploymentConfig = NOMINAL
    estimated_velocity: bool = False    # the policy observes the estimator's velocity, through the default noise


def _alone(**fields) -> DeploymentConfig:
    return dataclasses.replace(NOMINAL, **fields)


CONDITIONS = (
    Condition("nominal", "nominal"),
    Condition("latency_20ms", "latency 20 ms", _alone(latency_ms=(20.0, 20.0))),
    Condition("step_delay", "action one policy step (40 ms) late", _alone(whole_step_delay=1.0)),
    Condition("kp_0.8", "kp x0.8", _alone(kp_scale=(0.8, 0.8))),
    Condition("torque_0.7", "torque limit x0.7", _alone(torque_limit_scale=(0.7, 0.7))),
    Condition("damping_0.5", "joint damping +0.5 N m s/rad", _alone(joint_damping_add=(0.5, 0.5))),
    Condition("armature_0.01", "armature +0.01 kg m^2", _alone(armature_add=(0.01, 0.01))),
    Condition("com_3cm", "trunk CoM 3 cm off (random horizontal direction)", _alone(trunk_com_offset_m=(0.03, 0.03))),
    Condition("mass_1.1", "link masses x1.1", _alone(link_mass_scale=(1.1, 1.1))),
    Condition("solref_0.04", "contact twice as soft (solref 0.04 s)", _alone(contact_solref_s=(0.04, 0.04))),
    Condition("friction_0.4", "floor friction 0.4", _alone(friction_range=(0.4, 0.4))),
    Condition("estimated_velocity", "estimated velocity, default sensor noise", estimated_velocity=True),
    Condition("deploy", "all together: deploy ranges, estimated velocity, default noise", DEPLOY, True),
)


@dataclass(frozen=True)
class Targets:
    """What a --policy folder holds to evaluate."""

    experts: dict[str, Path]
    composite: Path | None
    estimator: Path | None


def find_targets(folder: str | os.PathLike) -> Targets:
    """An expert's folder, a composite's (multiskill.json) or a folder of them (policies/), and the
    velocity estimator beside them (estimator/, if there is one)."""
    folder = Path(folder)
    if (folder / "policy.json").is_file():
        from skillswitch.policies.saved import load_policy

        experts, composite, beside = {load_policy(folder).skill: folder}, None, folder.parent
    elif (folder / "multiskill.json").is_file():
        experts, composite, beside = {}, folder, folder.parent
    else:
        experts = {name: folder / name for name in EXPERTS if (folder / name / "policy.json").is_file()}
        composite = folder / "multiskill" if (folder / "multiskill" / "multiskill.json").is_file() else None
        beside = folder
        if not experts and composite is None:
            raise SkillswitchError(f"{folder} holds no expert (policy.json) nor composite (multiskill.json), nor a "
                                   "folder of them")
    estimator = beside / "estimator"
    return Targets(experts, composite, estimator if (estimator / "estimator.json").is_file() else None)


def _evaluate_expert(policy, condition: Condition, wrap, episodes: int, seed: int) -> dict:
    from skillswitch.evaluate.rollout import evaluate, evaluation_config

    config = evaluation_config(policy, policy.skill, deployment=condition.deployment)
    result = evaluate(config, policy.act, episodes=episodes, seed=seed, wrap=wrap)
    return {k: result[k] for k in EXPERT_METRICS if k in result}


def _evaluate_composite(policy, condition: Condition, wrap, episodes: int, seed: int) -> dict:
    from skillswitch.evaluate.multiskill import evaluate_multiskill

    result = evaluate_multiskill(policy, episodes=episodes, seed=seed, wrap=wrap,
                                 deployment=condition.deployment)
    return {k: result[k] for k in COMPOSITE_METRICS}


def robustness(folder: str | os.PathLike, episodes: int = 10, seed: int = DEFAULT_SEED,
               progress_bar: bool = True) -> dict:
    """Every CONDITIONS row for every policy in `folder` (`find_targets`), `episodes` deterministic episodes
    each (two batches for the composite) from `seed`.  A condition that needs the estimator is
    left out (estimated_velocity) or run on the true velocity (deploy) when there is none; each row
    says what ran."""
    from tqdm import tqdm

    from skillswitch.policies.estimator import load_estimator
    from skillswitch.policies.multiskill import load_multiskill
    from skillswitch.policies.saved import load_policy
    from skillswitch.tasks.sensors import DEFAULT_NOISE, sensing

    if episodes < 1:
        raise SkillswitchError(f"episodes must be >= 1, got {episodes}")
    start = time.monotonic()
    targets = find_targets(folder)
    estimator = load_estimator(targets.estimator) if targets.estimator is not None else None
    conditions = [c for c in CONDITIONS if estimator is not None or c.deployment != NOMINAL or not c.estimated_velocity]
    # each policy loaded once: every condition evaluates the same weights
    policies = {name: load_policy(path) for name, path in targets.experts.items()}
    if targets.composite is not None:
        policies["composite"] = load_multiskill(targets.composite)
    jobs = [(c, name, policy) for c in conditions for name, policy in policies.items()]
    experts = {name: {} for name in targets.experts}
    composite = {} if targets.composite else None
    with tqdm(total=len(jobs), desc="robustness", unit="eval", disable=not progress_bar, dynamic_ncols=True) as bar:
        for condition, name, policy in jobs:
            bar.set_postfix_str(f"{condition.name} {name}")
            estimated = condition.estimated_velocity and estimator is not None
            wrap = sensing(DEFAULT_NOISE, estimator, seed) if estimated else None
            if name == "composite":
                composite[condition.name] = _evaluate_composite(policy, condition, wrap, episodes, seed)
            else:
                experts[name][condition.name] = _evaluate_expert(policy, condition, wrap, episodes, seed)
            bar.update()
    return {"policy": str(folder), "episodes": episodes, "seed": seed,
            "estimator": None if targets.estimator is None else str(targets.estimator),
            "conditions": [{"name": c.name, "label": _label(c, estimator is not None),
                            "deployment": deployment_changes(c.deployment),
                            "estimated_velocity": c.estimated_velocity and estimator is not None} for c in conditions],
            "experts": experts, "composite": composite, "wall_s": time.monotonic() - start}


def _label(condition: Condition, has_estimator: bool) -> str:
    if condition.estimated_velocity and not has_estimator:
        return condition.label.split(",")[0] + ", true velocity (no estimator beside the policies)"
    return condition.label


def _number(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def _expert_cell(r: dict) -> str:
    if r.get("recovery_success_rate") is not None:
        return f"got up {_number(r['recovery_success_rate'])}"
    return f"{_number(r['fall_rate'])} {_number(r['contact_match'])} {_number(r['mean_forward_speed'])}"


def format_robustness(result: dict) -> str:
    """The result as a table: one row per condition; per expert falls, contact match and speed (m/s),
    get-up success for recovery, and the composite's goal reach, goals ahead reached and falls."""
    columns = [(name, lambda c, name=name: _expert_cell(result["experts"][name][c])) for name in result["experts"]]
    if result["composite"] is not None:
        columns.append(("composite", lambda c: " ".join(_number(result["composite"][c][k]) for k in
                                                         ("goal_reach_rate", "goal_reach_rate_front", "fall_rate"))))
    width = max(len(c["label"]) for c in result["conditions"])
    lines = [f"{result['episodes']} episodes from seed {result['seed']}; experts: falls, contact match, speed m/s "
             "(recovery: get-up success); composite: goal reach, goals ahead reached, episodes with a fall",
             f"{'condition':<{width}}  " + "  ".join(f"{name:>16}" for name, _ in columns)]
    for c in result["conditions"]:
        lines.append(f"{c['label']:<{width}}  " + "  ".join(f"{cell(c['name']):>16}" for _, cell in columns))
    return "\n".join(lines)
