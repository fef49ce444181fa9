"""Every Table 1 term and the goal-tracking terms against hand-computed values."""
import math

import numpy as np
import pytest

from skillswitch import rewards as R
from skillswitch.errors import SkillswitchError
from skillswitch.sim.physics import RobotState


def state(**overrides) -> RobotState:
    """One level, standing, motionless robot at the origin, with `overrides`."""
    fields = dict(
        base_pos=np.array([[0.0, 0.0, 0.25]]),
        base_quat=np.array([[1.0, 0.0, 0.0, 0.0]]),
        base_rot=np.eye(3)[None],
        lin_vel_world=np.zeros((1, 3)),
        ang_vel_base=np.zeros((1, 3)),
        joint_pos=np.zeros((1, 12)),
        joint_vel=np.zeros((1, 12)),
        joint_torque=np.zeros((1, 12)),
        foot_pos=np.array([[[0.18, -0.13, 0.02], [0.18, 0.13, 0.02], [-0.18, -0.13, 0.02], [-0.18, 0.13, 0.02]]]),
        foot_vel=np.zeros((1, 4, 3)),
        foot_force=np.full((1, 4), 30.0),
        foot_contact=np.ones((1, 4), dtype=bool),
        body_contact=np.zeros(1, dtype=bool),
        base_contact=np.zeros(1, dtype=bool),
        gravity_base=np.array([[0.0, 0.0, -1.0]]),
        lin_vel_heading=np.zeros((1, 3)),
        yaw_rate=np.zeros(1),
    )
    fields.update({k: np.asarray(v) for k, v in overrides.items()})
    return RobotState(**fields)


def yawed(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]])


def test_rbf_is_one_at_reference_and_sums_squared_errors():
    assert R.rbf(np.array([[1.0, 2.0]]), np.array([1.0, 2.0]), -3.0)[0] == 1.0
    assert R.rbf(np.array([[1.0, 2.0]]), np.array([0.0, 0.0]), -0.5)[0] == pytest.approx(math.exp(-0.5 * 5.0))
    assert R.rbf(np.array([0.3]), 0.1, -2.0)[0] == pytest.approx(math.exp(-2.0 * 0.04))


def references(num: int = 1, **given) -> R.TermReferences:
    return R.term_references(num, height_target=0.25, swing_height=0.08, speed_cap=4.0, **given)


def test_orientation():
    assert R.orientation(state(), references())[0] == 1.0
    g = np.array([[math.sin(0.3), 0.0, -math.cos(0.3)]])  # pitched by 0.3 rad
    expected = math.exp(-2.35 * (math.sin(0.3) ** 2 + (1 - math.cos(0.3)) ** 2))
    assert R.orientation(state(gravity_base=g), references())[0] == pytest.approx(expected)


def test_height():
    assert R.height(state(), references())[0] == 1.0
    assert R.height(state(base_pos=[[0, 0, 0.2]]), references())[0] == pytest.approx(math.exp(-51.16 * 0.05 ** 2))


def test_velocity_tracking_and_gallop_case():
    s = state(lin_vel_world=[[0.5, 0.1, 0.0]])
    target = np.array([[0.8, 0.0, 0.0]])   # each robot's
    assert R.velocity(s, references(target_velocity=target))[0] == pytest.approx(math.exp(-18.42 * (0.3 ** 2 + 0.1 ** 2)))
    turning = state(lin_vel_heading=[[0.8, 0.0, 0.0]], lin_vel_world=[[0.0, 0.8, 0.0]])   # the heading frame's, if asked
    assert R.velocity(turning, references(target_velocity=target, heading_frame=True))[0] == 1.0
    gallop = references(maximize_speed=True)
    assert R.velocity(state(lin_vel_world=[[3.0, 1.0, 0.0]]), gallop)[0] == pytest.approx(9.0)
    assert R.velocity(state(lin_vel_world=[[6.0, 0.0, 0.0]]), gallop)[0] == pytest.approx(16.0)
    assert R.velocity(state(lin_vel_world=[[-2.0, 0.0, 0.0]]), gallop)[0] == 0.0


def test_torque_and_joint_velocity():
    tau = np.zeros((1, 12))
    tau[0, [2, 5]] = (5.0, -3.0)
    assert R.torque(state(joint_torque=tau), references())[0] == pytest.approx(math.exp(-0.004 * 34.0))
    qd = np.full((1, 12), 2.0)
    assert R.joint_velocity(state(joint_vel=qd), references())[0] == pytest.approx(math.exp(-0.032 * 48.0))


def test_body_and_foot_contact():
    assert R.body_contact(state(), references())[0] == 1.0
    assert R.body_contact(state(body_contact=[True]), references())[0] == 0.0
    assert R.foot_contact(state(), references())[0] == 1.0
    assert R.foot_contact(state(foot_contact=[[False, False, True, False]]), references())[0] == 1.0
    assert R.foot_contact(state(foot_contact=np.zeros((1, 4), bool)), references())[0] == 0.0


def test_foot_placement_of_the_gaits_uses_the_floor_plane():
    assert R.foot_placement(state(), references())[0] == pytest.approx(1.0)
    shifted = state(base_pos=[[0.1, 0.0, 0.25]])
    assert R.foot_placement(shifted, references())[0] == pytest.approx(math.exp(-51.16 * 0.01))


def test_foot_placement_of_recovery_is_in_the_base_frame():
    s = state()
    nominal = s.foot_pos[0] - s.base_pos[0]
    recovery = references(nominal_feet_base=nominal, feet_under_trunk=False)
    assert R.foot_placement(s, recovery)[0] == pytest.approx(1.0)
    # rotate the whole robot by 90 deg yaw: feet in the base frame do not change
    rot = yawed(math.pi / 2)
    feet = s.base_pos[:, None] + np.einsum("nij,nkj->nki", rot, s.foot_pos - s.base_pos[:, None])
    assert R.foot_placement(state(base_rot=rot, foot_pos=feet), recovery)[0] == pytest.approx(1.0)
    off = nominal.copy()
    off[0, 2] += 0.1
    assert R.foot_placement(s, recovery._replace(nominal_feet_base=off))[0] == pytest.approx(math.exp(-51.16 * 0.01))
    wide = recovery._replace(nominal_feet_base=off, foot_placement_alpha=-12.79)
    assert R.foot_placement(s, wide)[0] == pytest.approx(math.exp(-12.79 * 0.01))
    # on its back with its feet in the standing pose (the base frame's): paid in full as Table 1 has it,
    # nothing with foot_placement_upright; on its side nothing, at 60 deg of roll half
    for roll, paid in ((math.pi, 0.0), (math.pi / 2, 0.0), (math.pi / 3, 0.5)):
        c, s_ = math.cos(roll), math.sin(roll)
        rolled = np.array([[[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]]])
        feet = s.base_pos[:, None] + np.einsum("nij,nkj->nki", rolled, s.foot_pos - s.base_pos[:, None])
        rolled_state = state(base_rot=rolled, foot_pos=feet)
        assert R.foot_placement(rolled_state, recovery)[0] == pytest.approx(1.0)
        assert R.foot_placement(rolled_state, recovery._replace(foot_placement_upright=True))[0] == \
            pytest.approx(paid, abs=1e-12)


def test_swing_and_stance():
    feet = state().foot_pos.copy()
    vel = np.zeros((1, 4, 3))
    assert R.swing_stance(state(), references())[0] == 1.0  # feet at rest: any height is fine
    feet[0, 0, 2] = 0.08
    vel[0, 0] = (1.0, 0.0, 0.3)  # a swinging foot at the swing height
    assert R.swing_stance(state(foot_pos=feet, foot_vel=vel), references())[0] == pytest.approx(1.0)
    vel[0, 1] = (0.3, 0.4, 0.0)  # a stance foot slipping at 0.5 m/s, 6 cm below the swing height
    assert R.swing_stance(state(foot_pos=feet, foot_vel=vel), references())[0] == pytest.approx(math.exp(-460.5 * (0.5 * 0.06) ** 2))


def test_yaw_rate():
    assert R.yaw_rate(state(yaw_rate=[0.5]), references())[0] == pytest.approx(math.exp(-7.47 * 0.25))
    assert R.yaw_rate(state(yaw_rate=[0.5]), references(yaw_rate_target=np.array([0.5])))[0] == 1.0


def test_reference_contact():
    contact = np.array([[True, False, False, True], [True, True, False, True]])
    desired = np.array([[True, False, False, True], [True, False, False, True]])
    np.testing.assert_array_equal(R.contact_match(contact, desired, False), [1.0, 0.0])
    np.testing.assert_array_equal(R.contact_match(contact, desired, True), [1.0, 0.75])
    s = random_state(2)._replace(foot_contact=contact)
    np.testing.assert_array_equal(R.reference_contact(s, references(2, desired_contact=desired, track_contact=True)), [1.0, 0.0])
    np.testing.assert_array_equal(R.reference_contact(s, references(2, desired_contact=desired)), [0.0, 0.0])  # recovery's


def test_weight_rows_are_table_2():
    """By name, every term in each row; the action rate and acceleration (not in Table 2) weigh 0."""
    row = lambda weights: [weights[name] for name in ("orientation", "height", "velocity", "torque", "joint_velocity",
                                                      "body_contact", "foot_contact", "foot_placement", "swing_stance",
                                                      "yaw_rate", "reference_contact", "action_rate",
                                                      "action_acceleration")]
    assert row(R.RECOVERY_WEIGHTS) == [0.189, 0.189, 0.114, 0.076, 0.076, 0.083, 0.083, 0.189, 0, 0, 0, 0, 0]
    assert row(R.GAIT_WEIGHTS) == [0.068, 0.068, 0.170, 0.017, 0.017, 0.048, 0, 0.034, 0.034, 0.068, 0.476, 0, 0]
    assert tuple(R.GAIT_WEIGHTS) == tuple(R.RECOVERY_WEIGHTS) == R.TERM_NAMES == tuple(R.TERMS)
    with pytest.raises(SkillswitchError, match="unknown reward term.*'heigth'"):
        R.weights_by_name(heigth=1.0)


def test_weighted_sum_applies_weights_by_name():
    order = ("torque", "velocity", "height")
    terms = {"height": np.array([1.0, 0.5]), "torque": np.array([0.2, 0.0]), "velocity": np.array([9.0, 9.0])}
    table = np.array([terms[name] for name in order])   # rows are the terms in `order`
    np.testing.assert_allclose(R.WeightedSum({"height": 2.0, "torque": 10.0}, order)(table), [4.0, 1.0])
    np.testing.assert_allclose(R.WeightedSum({"height": 0.0}, order)(table), [0.0, 0.0])
    with pytest.raises(SkillswitchError, match="foot_contact"):
        R.WeightedSum({"foot_contact": 1.0}, order)
    assert sum(R.GAIT_WEIGHTS.values()) == pytest.approx(1.0)


def random_state(n: int = 3) -> RobotState:
    """Robots in no particular state: every field drawn at random (the terms' formulas need no physics)."""
    rng = np.random.default_rng(0)
    normal = lambda *shape, scale=1.0: rng.normal(scale=scale, size=(n, *shape))
    return RobotState(base_pos=normal(3, scale=0.2), base_quat=normal(4), base_rot=normal(3, 3), lin_vel_world=normal(3),
                      ang_vel_base=normal(3), joint_pos=normal(12), joint_vel=normal(12, scale=3.0),
                      joint_torque=normal(12, scale=10.0), foot_pos=normal(4, 3, scale=0.2), foot_vel=normal(4, 3),
                      foot_force=normal(4), foot_contact=normal(4) > 0, body_contact=normal() > 0, base_contact=normal() > 0,
                      gravity_base=normal(3), lin_vel_heading=normal(3), yaw_rate=normal(scale=0.5))


def closed_form_terms(s: RobotState, r: R.TermReferences) -> dict[str, np.ndarray]:
    """Table 1's terms written out in numpy from the paper's formulas, independently of rewards.py's kernels."""
    phi = lambda error, alpha: np.exp(alpha * error)
    sq = lambda x: (x ** 2).reshape(len(x), -1).sum(axis=1)
    lin_vel = s.lin_vel_heading if r.heading_frame else s.lin_vel_world
    feet_base = np.einsum("nwa,nfw->nfa", s.base_rot, s.foot_pos - s.base_pos[:, None])
    speed = np.hypot(s.foot_vel[..., 0], s.foot_vel[..., 1])
    matched = (s.foot_contact == r.desired_contact).mean(axis=1)
    return {
        "orientation": phi(sq(s.gravity_base - [0.0, 0.0, -1.0]), -2.35),
        "height": phi((s.base_pos[:, 2] - r.height_target) ** 2, -51.16),
        "velocity": (np.clip(lin_vel[:, 0], 0.0, r.speed_cap) ** 2 if r.maximize_speed
                     else phi(sq(lin_vel - r.target_velocity), r.velocity_alpha)),
        "torque": phi(sq(s.joint_torque), -0.004),
        "joint_velocity": phi(sq(s.joint_vel), -0.032),
        "body_contact": 1.0 - s.body_contact,
        "foot_contact": s.foot_contact.any(axis=1).astype(float),
        "foot_placement": (phi(sq(s.base_pos[:, :2] - s.foot_pos[:, :, :2].mean(axis=1)), r.foot_placement_alpha)
                           if r.feet_under_trunk else
                           phi(sq(feet_base - r.nominal_feet_base), r.foot_placement_alpha)
                           * (np.maximum(s.base_rot[:, 2, 2], 0.0) if r.foot_placement_upright else 1.0)),
        "swing_stance": phi(sq((s.foot_pos[..., 2] - r.swing_height) * speed), -460.5),
        "yaw_rate": phi((s.yaw_rate - r.yaw_rate_target) ** 2, -7.47),
        "reference_contact": (0.0 * matched if not r.track_contact else matched if r.per_foot_contact
                              else (matched == 1.0).astype(float)),
        "action_rate": phi(sq(r.action - r.previous_action), -1.0),
        "action_acceleration": -sq(r.action - 2.0 * r.previous_action + r.action_before_previous),
    }


def assert_terms_match(table_by_name: dict, s: RobotState, r: R.TermReferences, context: str = "") -> None:
    expected = closed_form_terms(s, r)
    for name, values in table_by_name.items():
        np.testing.assert_allclose(values, expected[name], rtol=1e-12, atol=1e-15, err_msg=f"{context} {name}")


def test_every_variant_of_the_term_table_is_the_closed_form_of_each_term():
    s, rng = random_state(), np.random.default_rng(1)
    gait = references(3, action=rng.uniform(-1, 1, (3, 12)), previous_action=rng.uniform(-1, 1, (3, 12)),
                      action_before_previous=rng.uniform(-1, 1, (3, 12)),
                      desired_contact=rng.uniform(size=(3, 4)) > 0.5, target_velocity=np.array([[0.8, 0, 0], [0.0, 0, 0], [0.4, 0, 0]]),
                      yaw_rate_target=rng.normal(size=3), velocity_alpha=-5.0, track_contact=True)
    variants = {"gait": gait, "per foot": gait._replace(per_foot_contact=True),
                "turning": gait._replace(heading_frame=True), "gallop": gait._replace(maximize_speed=True),
                "recovery": gait._replace(track_contact=False, feet_under_trunk=False,
                                          nominal_feet_base=rng.normal(scale=0.2, size=(4, 3)))}
    variants["recovery, upright-paid"] = variants["recovery"]._replace(foot_placement_upright=True,
                                                                        foot_placement_alpha=-12.79)
    for context, r in variants.items():
        assert_terms_match(R.term_values(s, r), s, r, context)
        assert_terms_match({name: R.TERMS[name](s, r) for name in R.TERM_NAMES}, s, r, context + " by name")
    some = ("swing_stance", "height")   # a table of some terms, in the order asked
    np.testing.assert_array_equal(R.term_table(s, gait, R.term_slots(some)),
                                  [R.swing_stance(s, gait), R.height(s, gait)])
    with pytest.raises(SkillswitchError, match="unknown reward term.*'hieght'"):
        R.term_slots(("hieght",))
    with pytest.raises(SkillswitchError, match="unknown term reference.*height"):
        R.term_references(3, height=0.25)


@pytest.mark.parametrize("name, over", [("recovery", {}), ("trot", {}), ("gallop", {}),
                                        ("bound", {"per_foot_contact_reward": True}),
                                        ("pace", {"yaw_rate_command_range": (-1.0, 1.0)})])
def test_a_rollouts_rewards_are_the_closed_form_terms_weighted_by_table_2(name, over):
    """What the shipped policies were trained with: every step's terms, on the state the step returned."""
    from skillswitch.tasks.config import task_config
    from skillswitch.tasks.skills import SkillTask

    task = SkillTask(task_config(name, **over), num=3, seed=2)
    task.reset()
    rng = np.random.default_rng(5)
    for step in range(4):
        actions = rng.uniform(-1, 1, (3, 12))
        r = task.term_references(actions)   # the previous action and contact pattern of this step
        assert (r.track_contact, r.feet_under_trunk, r.maximize_speed, r.heading_frame, r.per_foot_contact) == (
            name != "recovery", name != "recovery", name == "gallop", name == "pace", name == "bound")
        _, reward, _, _, info = task.step(actions)
        s = task.sim.state
        assert_terms_match(info["reward_terms"], s, r, f"{name} step {step}")
        expected = closed_form_terms(s, r)
        np.testing.assert_allclose(reward, sum(task.config.weights[n] * expected[n] for n in R.TERM_NAMES), rtol=1e-12)


def test_goal_terms():
    goal = np.array([[3.0, 4.0]])
    s = state(lin_vel_world=[[0.6, 0.8, 0.0]])  # 1 m/s straight at the goal
    assert R.goal_position(s, goal)[0] == pytest.approx(math.exp(-0.74 * 25.0))
    assert R.goal_velocity(s, goal, 4.0)[0] == pytest.approx(1.0)
    assert R.goal_velocity(state(lin_vel_world=[[-0.6, -0.8, 0.0]]), goal, 4.0)[0] == 0.0
    assert R.goal_velocity(state(lin_vel_world=[[6.0, 8.0, 0.0]]), goal, 4.0)[0] == pytest.approx(16.0)
    # facing +x, goal at 53.13 deg: u = (0.6, 0.8, 0) in the base frame
    assert R.goal_heading(s, goal)[0] == pytest.approx(math.exp(-2.35 * (0.4 ** 2 + 0.8 ** 2)))
    # turned to face the goal: heading term is 1
    assert R.goal_heading(state(base_rot=yawed(math.atan2(4, 3))), goal)[0] == pytest.approx(1.0)
    r_g = R.goal_tracking(s, goal, height_target=0.25, speed_cap=4.0)[0]
    expected = 1.0 * 1.0 * (8 * math.exp(-0.74 * 25) + 4 * 1.0 + 4 * math.exp(-2.35 * 0.8))
    assert r_g == pytest.approx(expected)
    # tracking pays less when the trunk sags
    assert R.goal_tracking(state(base_pos=[[0, 0, 0.15]], lin_vel_world=[[0.6, 0.8, 0]]), goal, 0.25, 4.0)[0] < 0.7 * r_g
    # normalized: r_vg / cap^2 and the sum / 16, so at the goal's speed cap, facing it, on it, r_g is 1
    normalized = R.goal_tracking(s, goal, 0.25, 4.0, normalized=True)[0]
    assert normalized == pytest.approx((8 * math.exp(-0.74 * 25) + 4 * 1.0 / 16 + 4 * math.exp(-2.35 * 0.8)) / 16)
    at_cap = state(base_pos=[[3.0, 4.0, 0.25]], lin_vel_world=[[6.0, 0.0, 0.0]])
    assert R.goal_tracking(at_cap, np.array([[3.001, 4.0]]), 0.25, 4.0, normalized=True)[0] == pytest.approx(1.0)
    # speed_power 1: 2 m/s towards the goal pays half the term's range, not a quarter; still 1 at the cap
    two = state(lin_vel_world=[[1.2, 1.6, 0.0]])
    linear = R.goal_tracking(two, goal, 0.25, 4.0, normalized=True, speed_power=1.0)[0]
    squared = R.goal_tracking(two, goal, 0.25, 4.0, normalized=True)[0]
    assert linear - squared == pytest.approx(4 * (2.0 / 4.0 - 4.0 / 16.0) / 16)
    assert R.goal_velocity(two, goal, 4.0, power=1.0)[0] == pytest.approx(2.0)
    assert R.goal_tracking(at_cap, np.array([[3.001, 4.0]]), 0.25, 4.0, normalized=True,
                           speed_power=1.0)[0] == pytest.approx(1.0)
