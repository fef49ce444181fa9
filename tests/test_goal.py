"""The multi-skill goal task: observation, reward relabelling, episodes."""
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import skillswitch
from skillswitch import rewards as R
from skillswitch.errors import SkillswitchError
from skillswitch.tasks.goal import COMPONENTS, GOAL_OBS, GoalTask, goal_bearing, goal_config, relabel


def test_goal_env_passes_the_checker_and_never_terminates():
    env = skillswitch.make("goal")
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    fold = np.tile([0.0, 1.0, 1.0], 4).astype(np.float32)  # collapse onto the floor
    for step in range(1, 251):
        _, reward, terminated, truncated, info = env.step(fold)
        assert not terminated and np.isfinite(reward)
        assert set(info["components"]) == set(COMPONENTS) and isinstance(info["components"]["r_g"], float)
    assert truncated and step == 250


def test_goals_cover_the_training_distribution():
    task = GoalTask(goal_config(fallen_start_prob=0.0), num=200, seed=1)
    task.reset()
    rel = task.goal_xy - task.sim.state.base_pos[:, :2]
    d, theta = np.linalg.norm(rel, axis=1), np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
    assert d.min() >= 0 and d.max() <= 15 and d.max() > 13 and d.min() < 1
    assert theta.min() < -150 and theta.max() > 150


def test_near_goal_episodes_draw_from_the_near_range_and_only_in_training():
    plain = GoalTask(goal_config(fallen_start_prob=0.0), num=400, seed=1)
    plain.reset()
    config = goal_config(fallen_start_prob=0.0, near_goal_fraction=0.3, near_goal_distance_m=2.0)
    near = GoalTask(config, num=400, seed=1)
    near.reset()
    d, d0 = near.drawn_goal_distance, plain.drawn_goal_distance
    scaled = np.isclose(d, d0 * 2.0 / 15.0) & ~np.isclose(d, d0)
    # the same draw, scaled into [0, 2] m for about 30% of the episodes; the rest unchanged
    assert 0.22 < scaled.mean() < 0.38 and np.allclose(d[~scaled], d0[~scaled])
    assert d[scaled].max() <= 2.0 and (d < 2.0).mean() > 0.3
    # the search and every evaluation draw the task's own goals, not the training device's
    assert config.task_distribution().near_goal_fraction == 0.0 and config.near_goal_fraction == 0.3
    with pytest.raises(SkillswitchError, match="near_goal_distance_m = 20.0 lies beyond"):
        goal_config(near_goal_fraction=0.1, near_goal_distance_m=20.0)
    assert goal_config(goal_distance_max=1.0, x1=0.3, x2=0.6).near_goal_distance_m == 2.0   # unused: no near episodes
    with pytest.raises(SkillswitchError, match="near_goal_fraction"):
        goal_config(near_goal_fraction=1.5)


def test_goal_observation_is_in_the_heading_frame():
    task = GoalTask(goal_config(fallen_start_prob=0.0), num=1, seed=0)
    task.reset()
    task.set_goal(0, task.sim.state.base_pos[0, :2] + [0.0, 6.0])  # 6 m to the robot's left
    obs = task.observe(task.sim.state)
    np.testing.assert_allclose(obs[0, GOAL_OBS], [0.0, 6.0 / 15.0], atol=0.01)


def test_the_speed_command_slows_a_speed_commanded_expert_with_the_goal_off_the_heading():
    from skillswitch.policies.composite import expert_inputs

    features = dict(turning_experts=("trot", "pace"), speed_commanded_experts=("trot",))
    task = GoalTask(goal_config(fallen_start_prob=0.0, speed_turn_rate_max=2.0, speed_command_max=0.8, **features),
                    num=4, seed=0)
    task.reset()
    start = task.sim.state.base_pos[:, :2].copy()
    for i, bearing in enumerate(np.deg2rad([0.0, 60.0, 90.0, 180.0])):   # off the initial heading, +x
        task.set_goal(i, start[i] + 3.0 * np.array([np.cos(bearing), np.sin(bearing)]))
    obs = task.observe(task.sim.state)
    layout = task.layout
    assert layout.names[-3:] == ("turn_command", "speed_turn_command", "speed_command")
    np.testing.assert_allclose(obs[:, layout.slice("speed_command")][:, 0], [0.8, 0.4, 0.0, 0.0], atol=0.02)
    # the trot turns at up to speed_turn_rate_max, the pace at up to turn_rate_max (default 1)
    np.testing.assert_allclose(obs[:, layout.slice("speed_turn_command")][:, 0], [0.0, 2.0, 2.0, 2.0], atol=0.05)
    np.testing.assert_allclose(obs[:, layout.slice("turn_command")][:, 0], [0.0, 1.0, 1.0, 1.0], atol=0.05)
    trot, pace = expert_inputs(**features)[1:3]   # EXPERTS order: recovery, trot, pace, ...
    assert trot[-2:] == (layout.slice("speed_turn_command").start, layout.slice("speed_command").start)
    assert pace[-1] == layout.slice("turn_command").start and len(pace) == 24


PAPER = goal_config()


def components(*rows):
    """Named components from rows of (r_g, r_e, match_trot, match_bound, match_gallop, match_stand, fell),
    missing trailing values 0."""
    table = np.array([list(r) + [0.0] * (len(COMPONENTS) - len(r)) for r in rows])
    return dict(zip(COMPONENTS, table.T))


def test_relabel_picks_the_pattern_by_distance():
    comps = components([1.0, 0.5, 1.0, 0.0, 0.0],   # only the trot pattern matches
                       [1.0, 0.5, 0.0, 1.0, 0.0],   # only bound
                       [1.0, 0.5, 0.0, 0.0, 1.0])   # only gallop
    d = np.array([1.0, 3.0, 8.0])
    np.testing.assert_allclose(relabel(comps, d, 2.0, 5.0, PAPER), 0.6 + 0.2 * 1.0 + 0.1)
    # with x1 = 4 m the 3 m transition falls in the trot band, where its feet do not match
    np.testing.assert_allclose(relabel(comps, d, 4.0, 5.0, PAPER), [0.7 + 0.2, 0.7, 0.7 + 0.2])
    # the weights are GoalConfig's, by name
    only_contact = goal_config(weight_goal=0.0, weight_contact=1.0, weight_rest=0.0)
    np.testing.assert_allclose(relabel(comps, d, 2.0, 5.0, only_contact), 1.0)


def test_relabel_asks_for_standing_on_the_goal_when_told():
    comps = components([1.0, 0.5, 1.0, 0.0, 0.0, 0.0],    # trotting
                       [1.0, 0.5, 0.0, 0.0, 0.0, 1.0])    # standing
    d = np.array([0.3, 0.3])
    stand = goal_config(stand_at_goal_m=0.5)
    np.testing.assert_allclose(relabel(comps, d, 2.0, 5.0, PAPER), [0.9, 0.7])           # the paper: trot
    np.testing.assert_allclose(relabel(comps, d, 2.0, 5.0, stand), [0.7, 0.9])           # stand on the goal
    np.testing.assert_allclose(relabel(comps, d + 1.0, 2.0, 5.0, stand), [0.9, 0.7])


def test_relabel_charges_each_fall_when_told():
    comps = components([1.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0],    # trotting on
                       [1.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0])    # the same, but it went down this step
    d = np.array([1.0, 1.0])
    np.testing.assert_allclose(relabel(comps, d, 2.0, 5.0, PAPER), [0.9, 0.9])                        # the paper
    np.testing.assert_allclose(relabel(comps, d, 2.0, 5.0, goal_config(fall_penalty=2.0)), [0.9, -1.1])


def test_relabel_asks_for_the_bound_when_a_far_goal_is_off_the_heading():
    comps = components([1.0, 0.5, 0.0, 1.0, 0.0],    # bounding
                       [1.0, 0.5, 0.0, 0.0, 1.0])    # galloping
    far, mid = np.array([8.0, 8.0]), np.array([3.0, 3.0])
    behind, ahead = np.full(2, np.deg2rad(-150.0)), np.full(2, np.deg2rad(30.0))
    turn = goal_config(gallop_heading_deg=90.0)
    np.testing.assert_allclose(relabel(comps, far, 2.0, 5.0, PAPER), [0.7, 0.9])              # the paper: gallop
    np.testing.assert_allclose(relabel(comps, far, 2.0, 5.0, turn, behind), [0.9, 0.7])       # turn on the bound
    np.testing.assert_allclose(relabel(comps, far, 2.0, 5.0, turn, ahead), [0.7, 0.9])        # then gallop
    np.testing.assert_allclose(relabel(comps, mid, 2.0, 5.0, turn, behind), [0.9, 0.7])       # the mid band's own
    with pytest.raises(SkillswitchError, match="bearing"):
        relabel(comps, far, 2.0, 5.0, turn)


def test_relabel_asks_for_the_trot_in_every_band_when_the_goal_is_behind_when_told():
    comps = components([1.0, 0.5, 1.0, 0.0, 0.0],    # trotting
                       [1.0, 0.5, 0.0, 1.0, 0.0],    # bounding
                       [1.0, 0.5, 0.0, 0.0, 1.0])    # galloping
    behind, ahead = np.full(3, np.deg2rad(135.0)), np.full(3, np.deg2rad(-60.0))
    turn = goal_config(gallop_heading_deg=90.0, turn_heading_deg=120.0)
    for d in (1.0, 3.0, 8.0):   # near, mid, far: turn round on the trot
        np.testing.assert_allclose(relabel(comps, np.full(3, d), 2.0, 5.0, turn, behind), [0.9, 0.7, 0.7])
    np.testing.assert_allclose(relabel(comps, np.full(3, 8.0), 2.0, 5.0, turn, ahead), [0.7, 0.7, 0.9])  # gallop
    np.testing.assert_allclose(relabel(comps, np.full(3, 8.0), 2.0, 5.0, turn, np.full(3, np.deg2rad(100.0))),
                               [0.7, 0.9, 0.7])   # between the two angles: the bound
    with pytest.raises(SkillswitchError, match="turn_heading_deg < 180 needs each transition's goal bearing"):
        relabel(comps, np.full(3, 1.0), 2.0, 5.0, goal_config(turn_heading_deg=120.0))


def test_the_env_rewards_the_bound_for_a_far_goal_behind_it_when_told():
    config = goal_config(gallop_heading_deg=90.0, fallen_start_prob=0.0)
    task = GoalTask(config, num=2, seed=0)
    task.reset()
    start = task.sim.state.base_pos[:, :2]
    task.set_goal([0, 1], start + [[10.0, 0.0], [-10.0, 0.0]])   # 10 m ahead, 10 m behind
    rng = np.random.default_rng(0)
    r_f, asked, other = [], [], []
    for _ in range(20):
        obs, reward, _, _, info = task.step(rng.uniform(-0.3, 0.3, (2, 12)))
        comps, distance = info["components"], info["distance"]
        np.testing.assert_allclose(reward, relabel(comps, distance, task.x1, task.x2, config, goal_bearing(obs)))
        r_f.append((reward - 0.6 * comps["r_g"] - 0.2 * comps["r_e"]) / 0.2)
        gallop, bound = comps["match_gallop"], comps["match_bound"]
        asked.append([gallop[0], bound[1]])
        other.append([bound[0], gallop[1]])
        off = np.abs(np.rad2deg(goal_bearing(obs)))
        assert off[0] < 90 < off[1]                        # the one ahead stays ahead, the other behind
    np.testing.assert_allclose(r_f, asked, atol=1e-9)
    assert (np.array(asked) != np.array(other)).any(axis=0).all()   # the other pattern would have paid otherwise
    with pytest.raises(SkillswitchError, match="gallop_heading_deg"):
        goal_config(gallop_heading_deg=0.0)


def test_the_env_pays_speed_to_the_goal_with_the_configured_power():
    """The task's r_g is rewards.goal_tracking at the config's speed power, and the power is checked."""
    action = np.random.default_rng(0).uniform(-0.3, 0.3, (2, 12))
    for power in (2.0, 1.0):
        task = GoalTask(goal_config(goal_speed_power=power, normalized_goal_reward=True, fallen_start_prob=0.0),
                        num=2, seed=0)
        task.reset()
        r_g = task.step(action)[4]["components"]["r_g"]
        np.testing.assert_allclose(r_g, R.goal_tracking(task.sim.state, task.goal_xy, 0.25, 4.0, normalized=True,
                                                        speed_power=power))
    with pytest.raises(SkillswitchError, match="goal_speed_power"):
        goal_config(goal_speed_power=3.0)


def test_a_fall_is_charged_once_and_a_fallen_start_not_at_all():
    config = goal_config(fall_penalty=2.0, fallen_start_prob=0.0)
    task = GoalTask(config, num=2, seed=0)
    task.reset()
    zero = np.zeros((2, 12))
    for _ in range(10):
        comps = task.step(zero)[4]["components"]
        assert not comps["fell"].any()
    task.sim.reset_fallen([1], np.random.default_rng(0))       # knocked down between two steps
    fell = []
    for _ in range(10):
        _, reward, _, _, info = task.step(zero)
        comps, distance = info["components"], info["distance"]
        fell.append(comps["fell"].copy())
        np.testing.assert_allclose(reward, relabel(comps, distance, task.x1, task.x2, config))
    fell = np.array(fell)
    assert fell[:, 0].sum() == 0 and fell[:, 1].sum() == 1 and fell[0, 1] == 1   # once, the step it went down
    started_down = GoalTask(goal_config(fall_penalty=2.0, fallen_start_prob=1.0), num=2, seed=0)
    started_down.reset()
    assert started_down.fallen(started_down.sim.state).all()
    for _ in range(10):
        comps = started_down.step(zero)[4]["components"]
        assert not comps["fell"].any()


def test_env_reward_is_the_relabelled_components():
    task = GoalTask(goal_config(x1=1.5, x2=6.0), num=4, seed=3)
    task.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        _, reward, _, _, info = task.step(rng.uniform(-0.3, 0.3, (4, 12)))
        comps, distance = info["components"], info["distance"]
        np.testing.assert_allclose(reward, relabel(comps, distance, 1.5, 6.0, task.config))
    task.set_thresholds(0.5, 1.0)
    assert task.x1 == 0.5
    with pytest.raises(SkillswitchError, match="x1 < x2"):
        task.set_thresholds(3.0, 2.0)


def test_bad_goal_config():
    with pytest.raises(SkillswitchError, match="x1 < x2"):
        skillswitch.make("goal", x1=5.0, x2=2.0)
    with pytest.raises(SkillswitchError, match="unknown GoalConfig key"):
        skillswitch.make("goal", gait="trot")


def test_goal_task_pushes_move_the_robots():
    calm, pushed = (GoalTask(goal_config(fallen_start_prob=0.0, push_force=f, push_interval_s=0.2), num=2, seed=0)
                    for f in (0.0, 200.0))
    for task in (calm, pushed):
        task.reset()
        for _ in range(15):
            task.step(np.zeros((2, 12), np.float32))
    displacement = lambda t: np.linalg.norm(t.sim.state.base_pos[:, :2] - t.sim.models[0].qpos0[:2], axis=1)
    assert pushed.pushes is not None and calm.pushes is None
    assert (displacement(pushed) > displacement(calm) + 0.05).all()


def test_rest_weights_are_configurable_by_name():
    from skillswitch import rewards
    from skillswitch.tasks.goal import R_E_TERMS

    only_height = {t: float(t == "height") for t in R_E_TERMS}
    task = GoalTask(goal_config(rest_weights=only_height), num=2, seed=0)
    task.reset()
    _, _, _, _, info = task.step(np.zeros((2, 12)))
    references = rewards.term_references(2, height_target=task.config.base_height_target)
    np.testing.assert_allclose(info["components"]["r_e"], rewards.height(task.sim.state, references))
    with pytest.raises(SkillswitchError, match="rest_weights"):
        goal_config(rest_weights={"height": 1.0})


def test_a_fall_is_one_rule_for_the_task_and_the_evaluation():
    from skillswitch.evaluate.multiskill import robot_falls
    from skillswitch.tasks.falls import FallCounter

    # on its feet, one tilted step, down, briefly up, down again, 0.6 s up, down
    state = ["up"] * 15 + ["tilted"] + ["down"] * 3 + ["up"] * 5 + ["down"] * 2 + ["up"] * 15 + ["down"] * 3
    fallen = np.array([s == "down" for s in state])
    tilt = np.array([{"up": 5.0, "tilted": 45.0, "down": 80.0}[s] for s in state])
    height = np.where(fallen, 0.08, 0.25)
    counter = FallCounter(1)
    up = ~fallen & (tilt < 30)
    fell = [bool(counter.update(fallen[t:t + 1], up[t:t + 1])[0]) for t in range(len(state))]
    assert np.flatnonzero(fell).tolist() == [16, 41]   # the tilted step does not hide the first fall
    assert [f.onset for f in robot_falls(fallen, tilt, height)] == [16, 41]
    started_down = FallCounter(1)
    started_down.reset([0], started_down=np.array([True]))
    assert not started_down.update(np.array([True]), np.array([False]))[0]
