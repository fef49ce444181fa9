"""The five skill tasks through skillswitch.make / make_vec."""
import re

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import skillswitch
from skillswitch.errors import SkillswitchError
from skillswitch.rewards import GAIT_WEIGHTS, TERM_NAMES
from skillswitch.tasks import TASK_NAMES, skill_layout
from skillswitch.tasks.config import task_config
from skillswitch.tasks.skills import SkillTask

GAITS = ("trot", "pace", "bound", "gallop")


@pytest.mark.parametrize("name", TASK_NAMES)
def test_env_passes_gymnasium_checker(name):
    env = skillswitch.make(name)
    check_env(env, skip_render_check=True)
    periodic = name != "recovery"
    assert env.observation_space.shape == (sum(n for _, n in skill_layout(periodic).blocks),)
    assert env.action_space.shape == (12,) and env.action_space.low.min() == -1.0


@pytest.mark.parametrize("name", TASK_NAMES)
def test_random_rollout_of_250_steps_has_no_nans(name):
    env = skillswitch.make(name)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(250):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 12).astype(np.float32))
        terms = info["reward_terms"]
        assert set(terms) == set(TERM_NAMES) and np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert reward == pytest.approx(sum(w * terms[name] for name, w in env.config.weights.items()))
        bounds = {"velocity": (0.0, np.inf), "action_acceleration": (-np.inf, 0.0)}   # the gallop's v^2, a penalty
        assert all(bounds.get(name, (0.0, 1.0))[0] <= v <= bounds.get(name, (0.0, 1.0))[1] for name, v in terms.items())
        if terminated or truncated:
            obs, _ = env.reset()


def test_recovery_starts_on_the_ground_and_never_terminates():
    env = skillswitch.make("recovery")
    for seed in range(5):
        env.reset(seed=seed)
        s = env.task.sim.state
        assert s.base_pos[0, 2] < 0.3
        assert s.body_contact[0] or np.rad2deg(s.tilt[0]) > 45
    steps = 0
    truncated = terminated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(np.zeros(12, np.float32))
        steps += 1
    assert truncated and not terminated and steps == 250


def test_gait_episode_is_10_s_and_ends_on_a_fall():
    env = skillswitch.make("trot")
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[:3], [0, 0, -1], atol=0.01)
    for step in range(1, 251):
        _, _, terminated, truncated, _ = env.step(np.zeros(12, np.float32))
        assert not terminated
        if truncated:
            break
    assert step == 250
    # legs folded under the trunk: the body hits the floor and the episode ends
    env.reset(seed=0)
    fold = np.tile([0.0, 1.0, 1.0], 4).astype(np.float32)
    ended = [env.step(fold)[2] for _ in range(25)]
    assert any(ended)


def test_reference_contact_follows_the_phase_clock():
    env = skillswitch.make("trot", random_initial_phase=False)
    env.reset(seed=0)
    desired = []
    for _ in range(10):
        desired.append(env.task.desired_contact[0].copy())
        env.step(np.zeros(12, np.float32))
    desired = np.array(desired)
    assert np.array_equal(desired[:, 0], desired[:, 3]) and np.array_equal(desired[:, 1], desired[:, 2])
    assert desired[:, 0].sum() == 5  # half of a 10-step stride


def test_vector_env_autoresets_with_final_obs_and_is_seeded():
    def run(seed):
        vec = skillswitch.make_vec("bound", num_envs=3, episode_steps=5)
        obs, _ = vec.reset(seed=seed)
        trace = [obs]
        for _ in range(5):
            obs, reward, terminated, truncated, infos = vec.step(np.zeros((3, 12), np.float32))
            trace.append(obs)
        return np.array(trace), truncated, infos

    trace, truncated, infos = run(7)
    assert truncated.all() and "final_obs" in infos and infos["_final_obs"].all()
    assert not np.allclose(infos["final_obs"], trace[-1])  # obs is the new episode's first
    assert set(infos["reward_terms"]) == set(TERM_NAMES) and infos["reward_terms"]["height"].shape == (3,)
    again, _, _ = run(7)
    np.testing.assert_array_equal(trace, again)
    assert not np.array_equal(trace, run(8)[0])


def test_overrides_reach_the_simulation():
    env = skillswitch.make("pace", friction_range=(0.5, 0.6), push_force=200.0, push_interval_s=0.2,
                           payload_range=(1.0, 2.0), weights={"torque": 0.5})
    env.reset(seed=0)
    assert 0.5 <= env.task.sim.friction()[0] <= 0.6
    assert 12.458 + 1.0 <= env.task.sim.models[0].body_mass.sum() <= 12.458 + 2.0
    assert env.config.weights["torque"] == 0.5 and env.config.weights["orientation"] == GAIT_WEIGHTS["orientation"]
    speeds = []
    for _ in range(20):
        env.step(np.zeros(12, np.float32))
        speeds.append(np.linalg.norm(env.task.sim.state.lin_vel_world[0, :2]))
    assert max(speeds) > 0.3  # the pushes moved the robot


def test_speed_curriculum_leads_the_measured_speed_and_never_drops():
    env = skillswitch.make("bound", target_speed=1.6, speed_curriculum_lead=0.3, speed_curriculum_start=0.4,
                           velocity_alpha=-6.0)
    c, task = env.config, env.task
    assert c.speed_curriculum and (task.target_velocity[:, 0] == 1.6).all()  # outside training: the final target
    assert c.next_speed_target(0.4, 0.05) == pytest.approx(0.4)   # slower than the lead: stays
    assert c.next_speed_target(0.4, 0.5) == pytest.approx(0.8)
    assert c.next_speed_target(0.8, 0.2) == pytest.approx(0.8)    # a bad epoch does not lower it
    assert c.next_speed_target(1.2, 1.5) == pytest.approx(1.6)    # capped at target_speed
    env.reset(seed=0)
    task.set_speed_target(0.4)
    slow = task.reward_terms(task.sim.state, task.previous_action)["velocity"]
    task.set_speed_target(None)
    fast = task.reward_terms(task.sim.state, task.previous_action)["velocity"]
    # a standing robot: exp(-6 * 0.4^2) against exp(-6 * 1.6^2)
    assert slow[0] == pytest.approx(np.exp(-6 * 0.16), abs=0.02) and fast[0] == pytest.approx(np.exp(-6 * 2.56), abs=1e-3)


@pytest.mark.parametrize("kwargs, message", [
    (dict(name="walk"), "unknown task 'walk'; valid tasks: recovery, trot, pace, bound, gallop, goal"),
    (dict(name="trot", frcition=0.5), "unknown TaskConfig key(s) 'frcition'; valid keys: name, gait"),
    (dict(name="trot", friction=-0.2), "TaskConfig.friction = -0.2 is out of range; valid: > 0"),
    (dict(name="bound", gait_period=0.0), "TaskConfig.gait_period = 0.0 is out of range; valid: > 0"),
    (dict(name="gallop", gait="canter"), "TaskConfig.gait = 'canter' is out of range; valid: None or one of trot"),
    (dict(name="trot", weights={"speed": 1.0}), "unknown reward term(s) 'speed'; valid terms: orientation"),
    (dict(name="trot", action_scale=(0.3, 0.3)), "TaskConfig.action_scale = (0.3, 0.3) is out of range"),
    (dict(name="gallop", speed_curriculum_lead=0.3), "speed_curriculum_lead needs a target_speed"),
    (dict(name="trot", velocity_alpha=1.0), "TaskConfig.velocity_alpha = 1.0 is out of range; valid: < 0"),
])
def test_bad_input_names_the_problem(kwargs, message):
    kwargs = dict(kwargs)
    with pytest.raises(SkillswitchError) as err:
        skillswitch.make(kwargs.pop("name"), **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_turn_command_is_observed_tracked_and_recorded():
    env = skillswitch.make("trot", yaw_rate_command_range=(-1.0, 1.0))
    obs, _ = env.reset(seed=0)
    task = env.task
    assert obs.shape == (24,) and obs[-1] == pytest.approx(task.yaw_rate_command[0])
    assert -1.0 <= task.yaw_rate_command[0] <= 1.0
    assert skill_layout(True, True).blocks[-1] == ("yaw_rate_command", 1)
    s = task.sim.state
    task.yaw_rate_command[:] = 0.0
    still = task.reward_terms(s, task.previous_action)["yaw_rate"][0]
    task.yaw_rate_command[:] = 1.0
    turning = task.reward_terms(s, task.previous_action)["yaw_rate"][0]
    # a robot standing still holds its heading: paid for a zero command, not for a turn of 1 rad/s
    assert still > 0.95 and turning == pytest.approx(np.exp(-7.47), rel=0.2)
    from skillswitch.tasks.skills import policy_metadata

    assert tuple(policy_metadata(task)["observation_layout"][-1]) == ("yaw_rate_command", 1)
    with pytest.raises(SkillswitchError, match="recovery has no turn command"):
        skillswitch.make("recovery", yaw_rate_command_range=(-1.0, 1.0))


def test_a_speed_command_is_drawn_per_episode_observed_and_tracked():
    task = SkillTask(task_config("trot", yaw_rate_command_range=(-2.0, 2.0), speed_command_range=(0.0, 0.8)),
                     num=64, seed=0)
    obs = task.reset()
    layout = task.layout
    assert layout.names[-2:] == ("yaw_rate_command", "speed_command") and task.obs_dim == 25
    command = obs[:, layout.slice("speed_command")][:, 0]
    np.testing.assert_allclose(command, task.speed_command, rtol=1e-6)
    assert command.min() >= 0.0 and command.max() <= 0.8 and command.std() > 0.15   # drawn, not fixed
    # the command is the speed the velocity term tracks: one array, not two kept in step
    assert np.shares_memory(task.speed_command, task.target_velocity)
    # standing still: paid fully at a command of 0, at exp(alpha * 0.8^2) at 0.8
    task.speed_command[:2] = (0.0, 0.8)
    velocity = task.reward_terms(task.sim.state, task.previous_action)["velocity"][:2]
    np.testing.assert_allclose(velocity, [1.0, np.exp(task.config.velocity_alpha * 0.64)], rtol=0.05)
    task.reset([0])   # a new episode, a new draw; the others keep theirs
    assert task.target_velocity[0, 0] == task.speed_command[0] and task.speed_command[1] == 0.8


@pytest.mark.parametrize("kwargs, message", [
    (dict(name="recovery", speed_command_range=(0.0, 0.5)), "speed_command_range is for a gait"),
    (dict(name="gallop", speed_command_range=(0.0, 0.5)), "speed_command_range is for a gait"),
    (dict(name="trot", speed_command_range=(0.0, 0.5)), "target_speed 0.8 (the evaluation's command) lies outside"),
    (dict(name="trot", speed_command_range=(0.5, 0.2)), "TaskConfig.speed_command_range = (0.5, 0.2) is out of range"),
])
def test_bad_speed_commands_name_the_problem(kwargs, message):
    with pytest.raises(SkillswitchError, match=re.escape(message)):
        task_config(kwargs.pop("name"), **kwargs)


def test_action_rate_term_scores_how_much_the_action_changed():
    """1 for a repeated action, lower the more it changes; weight 0 in the paper's rows, so returns keep Table 2."""
    from skillswitch.rewards import RECOVERY_WEIGHTS, action_rate

    assert GAIT_WEIGHTS["action_rate"] == 0.0 and RECOVERY_WEIGHTS["action_rate"] == 0.0
    task = SkillTask(task_config("pace", weights={"action_rate": 0.1}), num=2, seed=0)
    task.reset()
    same = np.zeros((2, 12), np.float32)
    rate = task.step(same)[4]["reward_terms"]["action_rate"]
    assert rate == pytest.approx(1.0)
    jump = np.full((2, 12), 0.3, np.float32)
    rate = task.step(jump)[4]["reward_terms"]["action_rate"]
    assert rate == pytest.approx(np.exp(-1.0 * 12 * 0.09))
    rate = task.step(jump)[4]["reward_terms"]["action_rate"]
    assert rate == pytest.approx(1.0)
    task.reset([0])  # a new episode starts from the nominal pose's action
    rate = task.step(jump)[4]["reward_terms"]["action_rate"]
    assert rate[0] == pytest.approx(np.exp(-1.0 * 12 * 0.09)) and rate[1] == pytest.approx(1.0)
    assert action_rate(task.sim.state, task.term_references(same)).shape == (2,)


def test_action_acceleration_term_charges_chatter_and_spares_a_steady_change():
    """-|a_t - 2 a_{t-1} + a_{t-2}|^2: 0 for an action changing at a steady rate, -12 (4 a)^2 for one
    flipping sign each step; an episode starts from two nominal-pose actions."""
    assert GAIT_WEIGHTS["action_acceleration"] == 0.0
    task = SkillTask(task_config("pace", weights={"action_acceleration": 0.1}), num=2, seed=0)
    task.reset()
    terms = lambda a: task.step(np.full((2, 12), a, np.float32))[4]["reward_terms"]
    assert terms(0.1)["action_acceleration"] == pytest.approx(-12 * 0.1 ** 2)   # 0.1 - 0 + 0
    ramp = terms(0.2)   # 0.2 - 2 * 0.1 + 0: a steady change costs nothing, the action rate charges it
    assert ramp["action_acceleration"] == pytest.approx(0.0, abs=1e-12)
    assert ramp["action_rate"] == pytest.approx(np.exp(-12 * 0.01))
    assert terms(-0.2)["action_acceleration"] == pytest.approx(-12 * 0.5 ** 2)   # -0.2 - 2 * 0.2 + 0.1
    chatter = terms(0.2)   # 0.2 - 2 * (-0.2) + 0.2: flipping sign, 4x the amplitude (the action rate sees 2x)
    assert chatter["action_acceleration"] == pytest.approx(-12 * 0.8 ** 2)
    assert chatter["action_rate"] == pytest.approx(np.exp(-12 * 0.4 ** 2))
    task.reset([0])   # robot 0 starts again from the nominal pose's action, robot 1 goes on
    first = terms(0.2)["action_acceleration"]
    assert first[0] == pytest.approx(-12 * 0.2 ** 2) and first[1] == pytest.approx(-12 * 0.4 ** 2)


def test_the_patterns_feet_down_are_observed_after_the_clock_when_asked():
    """The pattern at the clock's phase: the phase the next action is taken for, whose feet the
    contact term then compares with."""
    task = SkillTask(task_config("gallop", yaw_rate_command_range=(0.5, 0.5), observe_desired_contact=True), num=3, seed=0)
    assert [name for name, _ in task.layout.blocks][-3:] == ["phase_sin_cos", "desired_contact", "yaw_rate_command"]
    obs, seen = task.reset(), []
    for _ in range(12):
        np.testing.assert_array_equal(obs[:, 23:27], task.pattern.desired_contact(task.clock.phase))
        seen.append(obs[:, 23:27])
        obs = task.step(np.zeros((3, 12), np.float32))[0]
    assert task.obs_dim == 21 + 2 + 4 + 1 and obs[0, 27] == pytest.approx(0.5)
    assert 0.2 < np.mean(seen) < 0.5   # the gallop's duty, 0.35: each foot both down and up
    with pytest.raises(SkillswitchError, match="observe_desired_contact is for the gaits"):
        task_config("recovery", observe_desired_contact=True)


def test_previous_action_is_observed_last_when_asked():
    task = SkillTask(task_config("pace", yaw_rate_command_range=(0.5, 0.5), observe_previous_action=True), num=2, seed=0)
    obs = task.reset()
    assert task.obs_dim == 21 + 2 + 1 + 12 == obs.shape[1]
    np.testing.assert_array_equal(obs[:, -12:], 0.0)
    action = np.linspace(-0.5, 0.5, 24, dtype=np.float32).reshape(2, 12)
    obs, *_ = task.step(action)
    np.testing.assert_allclose(obs[:, -12:], action)
    assert obs[0, 23] == pytest.approx(0.5)  # the turn command keeps its place
    assert [name for name, _ in skill_layout(True, True, True).blocks][-2:] == ["yaw_rate_command", "previous_action"]
