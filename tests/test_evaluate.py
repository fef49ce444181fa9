"""Evaluation metrics on known rollouts."""
import numpy as np
import pytest

from skillswitch.evaluate.rollout import evaluate, recovery_times
from skillswitch.tasks import task_config


def test_recovery_time_needs_a_half_second_hold_within_three_seconds():
    T, dt = 250, 0.04
    tilt = np.full((T, 4), 90.0)
    height = np.full((T, 4), 0.1)
    # robot 0 stands up at 1.0 s and stays; robot 1 is up for only 0.4 s;
    # robot 2 gets up at 2.8 s (hold completes too late); robot 3 never does
    tilt[24:, 0], height[24:, 0] = 5.0, 0.25
    tilt[30:40, 1], height[30:40, 1] = 5.0, 0.25
    tilt[69:, 2], height[69:, 2] = 5.0, 0.25
    times = recovery_times(tilt, height)
    assert times[0] == pytest.approx(25 * dt)
    assert np.isnan(times[1:]).all()


def test_standing_still_scores_as_standing():
    hold = lambda obs: np.zeros((len(obs), 12))  # noqa: E731 - the nominal pose
    result = evaluate(task_config("trot"), hold, episodes=3, seed=5)
    assert result["fall_rate"] == 0.0
    assert abs(result["mean_forward_speed"]) < 0.05
    assert result["gait"] == "none"  # no footfalls
    assert result["contact_match"] < 0.01  # all feet down never matches a trot
    assert result["cost_of_transport"] is None  # it did not move
    rec = evaluate(task_config("recovery"), hold, episodes=3, seed=5)
    assert rec["recovery_success_rate"] == 0.0 and rec["fall_rate"] > 0.5


def test_evaluation_is_reproducible_and_seeded():
    rng = np.random.default_rng(0)
    table = rng.uniform(-0.3, 0.3, size=(23, 12))
    policy = lambda obs: np.tanh(obs @ table)  # noqa: E731
    a = evaluate(task_config("pace"), policy, episodes=2, seed=11)
    b = evaluate(task_config("pace"), policy, episodes=2, seed=11)
    c = evaluate(task_config("pace"), policy, episodes=2, seed=12)
    assert a == b and a["mean_episode_return"] != c["mean_episode_return"]


def test_a_turning_expert_is_evaluated_at_a_fixed_turn_command_and_follows_it(tmp_path):
    from pathlib import Path

    from skillswitch.errors import SkillswitchError
    from skillswitch.evaluate.rollout import evaluation_config
    from skillswitch.policies.saved import load_policy, save_policy
    from skillswitch.tasks.skills import SkillTask, policy_metadata

    trot = load_policy(Path(__file__).resolve().parents[1] / "policies" / "trot")   # trained on [-1, 1] rad/s
    for command in (0.5, -0.5):
        config = evaluation_config(trot, "trot", yaw_rate=command)
        assert config.yaw_rate_command_range == (command, command)
        result = evaluate(config, trot.act, episodes=4, seed=0)
        # measured: 0.471 rad/s at +0.5, -0.450 at -0.5 (straight: 0.001)
        assert result["yaw_rate_command"] == command and result["fall_rate"] == 0.0
        assert np.sign(result["mean_yaw_rate"]) == np.sign(command)
        assert abs(result["mean_yaw_rate"] - command) <= 0.1
    with pytest.raises(SkillswitchError, match="lies outside the turn commands"):
        evaluation_config(trot, "trot", yaw_rate=1.5)
    straight = SkillTask(task_config("trot"))
    weights = {"w0": np.zeros((straight.obs_dim, 8), np.float32), "b0": np.zeros(8, np.float32),
               "w1": np.zeros((8, 24), np.float32), "b1": np.zeros(24, np.float32),
               "log_std_min": np.float32(-5), "log_std_max": np.float32(2)}
    untrained_to_turn = load_policy(save_policy(tmp_path / "straight", weights, policy_metadata(straight)))
    with pytest.raises(SkillswitchError, match="trained without a turn command"):
        evaluation_config(untrained_to_turn, "trot", yaw_rate=0.5)


def test_a_speed_commanded_expert_is_evaluated_at_its_target_speed_or_the_one_asked(tmp_path):
    from pathlib import Path

    from skillswitch.errors import SkillswitchError
    from skillswitch.evaluate.rollout import evaluation_config
    from skillswitch.policies.saved import load_policy, save_policy
    from skillswitch.tasks.skills import SkillTask, policy_metadata

    task = SkillTask(task_config("trot", yaw_rate_command_range=(-2.0, 2.0), speed_command_range=(0.0, 0.8)))
    weights = {"w0": np.zeros((task.obs_dim, 8), np.float32), "b0": np.zeros(8, np.float32),
               "w1": np.zeros((8, 24), np.float32), "b1": np.zeros(24, np.float32),
               "log_std_min": np.float32(-5), "log_std_max": np.float32(2)}
    commanded = load_policy(save_policy(tmp_path / "commanded", weights, policy_metadata(task)))
    assert commanded.speed_command_range == [0.0, 0.8]
    nominal = evaluation_config(commanded, "trot")
    assert nominal.speed_command_range == (0.8, 0.8) and nominal.target_speed == 0.8
    slow = evaluation_config(commanded, "trot", speed=0.3, yaw_rate=1.5)
    assert slow.speed_command_range == (0.3, 0.3) and slow.target_speed == 0.3
    assert slow.yaw_rate_command_range == (1.5, 1.5)
    result = evaluate(slow, commanded.act, episodes=2, seed=0)
    assert result["speed_command"] == 0.3 and result["speed_target"] == 0.3
    with pytest.raises(SkillswitchError, match=r"speed=1.0 lies outside the speed commands .* \[0, 0.8\] m/s"):
        evaluation_config(commanded, "trot", speed=1.0)
    trot = load_policy(Path(__file__).resolve().parents[1] / "policies" / "trot")   # one speed, 0.8 m/s
    with pytest.raises(SkillswitchError, match="trained without a speed command"):
        evaluation_config(trot, "trot", speed=0.5)
    assert evaluation_config(trot, "trot").speed_command_range is None
