"""Every policy shipped in policies/ loads with numpy alone and still does its skill.

A broken export, a changed observation layout or action mapping, or a physics
change that the policy no longer copes with fails here.  (That each shipped
record is what its policy does: test_shipped_records.py.)
"""
import json
from pathlib import Path

import pytest

from skillswitch.evaluate.rollout import evaluate, evaluation_config
from skillswitch.policies.saved import load_policy
from skillswitch.tasks.goal import EXPERTS

SHIPPED = Path(__file__).resolve().parents[1] / "policies"
SKILLS = sorted(p.name for p in SHIPPED.glob("*") if (p / "policy.json").is_file())
GAITS = [skill for skill in SKILLS if skill != "recovery"]
EPISODES, SEED = 4, 123   # whole episodes (10 s, 9 s of them measured), other starts than eval.json's


def test_every_expert_is_shipped():
    assert SKILLS == sorted(EXPERTS)


@pytest.mark.parametrize("skill", GAITS)
def test_a_shipped_gait_runs_at_its_target_speed_in_its_footfall_pattern(skill):
    policy = load_policy(SHIPPED / skill)
    shipped = json.loads((SHIPPED / skill / "eval.json").read_text())
    result = evaluate(evaluation_config(policy, skill), policy.act, episodes=EPISODES, seed=SEED)
    target = policy.metadata["task_config"]["target_speed"]
    assert result["fall_rate"] == 0.0
    assert result["gait"] == policy.metadata["gait"]["pattern"] == skill
    assert abs(result["mean_forward_speed"] / target - 1.0) <= 0.2
    assert result["contact_match"] == pytest.approx(shipped["contact_match"], abs=0.06)


def test_the_shipped_recovery_expert_gets_up_as_fast_as_its_eval_json_says():
    policy = load_policy(SHIPPED / "recovery")
    shipped = json.loads((SHIPPED / "recovery" / "eval.json").read_text())
    result = evaluate(evaluation_config(policy, "recovery"), policy.act, episodes=EPISODES, seed=SEED)
    assert result["recovery_success_rate"] == 1.0 and result["fall_rate"] == 0.0
    assert result["mean_recovery_time_s"] == pytest.approx(shipped["mean_recovery_time_s"], abs=0.2)
