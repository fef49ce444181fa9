"""Every policy shipped in policies/ loads with numpy alone and still does its skill.

A broken export, a changed observation layout or action mapping, or a physics
change that the policy no longer copes with fails here.
"""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from skillswitch.evaluate.rollout import evaluate, evaluation_config
from skillswitch.policies.saved import load_policy

SHIPPED = Path(__file__).resolve().parents[1] / "policies"
SKILLS = sorted(p.name for p in SHIPPED.glob("*") if (p / "policy.json").is_file() and p.name != "multiskill")


def test_something_is_shipped():
    assert SKILLS, "no shipped single-skill policy in policies/"


@pytest.mark.parametrize("skill", SKILLS)
def test_shipped_policy_does_its_skill(skill):
    policy = load_policy(SHIPPED / skill)
    config = evaluation_config(policy, skill)
    result = evaluate(dataclasses.replace(config, episode_steps=100), policy.act, episodes=3, seed=123)
    if skill == "recovery":
        assert result["recovery_success_rate"] >= 0.6
    else:
        assert result["fall_rate"] == 0.0
        assert result["contact_match"] > 0.5
        assert result["mean_forward_speed"] > 0.2


@pytest.mark.parametrize("skill", SKILLS)
def test_shipped_policy_matches_its_eval_json(skill):
    """The shipped numbers are what the shipped weights do (same seed, same episodes;
    tolerances allow for floating-point differences between CPUs)."""
    shipped = json.loads((SHIPPED / skill / "eval.json").read_text())
    policy = load_policy(SHIPPED / skill)
    again = evaluate(evaluation_config(policy, skill), policy.act, episodes=shipped["episodes"], seed=shipped["seed"])
    assert again["gait"] == shipped["gait"]
    assert again["fall_rate"] == pytest.approx(shipped["fall_rate"], abs=0.1)
    assert again["mean_forward_speed"] == pytest.approx(shipped["mean_forward_speed"], abs=0.05)
    assert again["contact_match"] == pytest.approx(shipped["contact_match"], abs=0.05)
    assert np.isfinite(again["mean_episode_return"])


MULTISKILL = SHIPPED / "multiskill"


@pytest.mark.skipif(not (MULTISKILL / "multiskill.json").is_file(), reason="no composite shipped in policies/multiskill")
def test_shipped_composite_composes_the_shipped_experts_and_matches_its_eval_json():
    from skillswitch.evaluate.multiskill import evaluate_multiskill
    from skillswitch.policies.multiskill import load_multiskill

    policy = load_multiskill(MULTISKILL)  # refuses experts whose files changed since it was shipped
    shipped = json.loads((MULTISKILL / "eval.json").read_text())
    again = evaluate_multiskill(policy, episodes=shipped["episodes"], seed=shipped["seed"])
    for key in ("goal_reach_rate", "goal_reach_rate_front", "fall_rate"):
        assert again[key] == pytest.approx(shipped[key], abs=0.1), key
    for band, stats in shipped["bands"].items():
        if stats["steps"]:
            assert again["bands"][band]["dominant_fraction"] == pytest.approx(stats["dominant_fraction"], abs=0.1), band
