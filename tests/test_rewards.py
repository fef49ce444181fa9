"""Every Table 1 term and the goal-tracking terms against hand-computed values."""
import math

import numpy as np
import pytest

from skillswitch import rewards as R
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


def test_orientation():
    assert R.orientation(state())[0] == 1.0
    g = np.array([[math.sin(0.3), 0.0, -math.cos(0.3)]])  # pitched by 0.3 rad
    expected = math.exp(-2.35 * (math.sin(0.3) ** 2 + (1 - math.cos(0.3)) ** 2))
    assert R.orientation(state(gravity_base=g))[0] == pytest.approx(expected)


def test_height():
    assert R.height(state(), 0.25)[0] == 1.0
    assert R.height(state(base_pos=[[0, 0, 0.2]]), 0.25)[0] == pytest.approx(math.exp(-51.16 * 0.05 ** 2))


def test_velocity_tracking_and_gallop_case():
    s = state(lin_vel_world=[[0.5, 0.1, 0.0]])
    assert R.velocity_tracking(s, np.array([0.8, 0, 0]))[0] == pytest.approx(math.exp(-18.42 * (0.3 ** 2 + 0.1 ** 2)))
    assert R.velocity_maximizing(state(lin_vel_world=[[3.0, 1.0, 0.0]]), 4.0)[0] == pytest.approx(9.0)
    assert R.velocity_maximizing(state(lin_vel_world=[[6.0, 0.0, 0.0]]), 4.0)[0] == pytest.approx(16.0)
    assert R.velocity_maximizing(state(lin_vel_world=[[-2.0, 0.0, 0.0]]), 4.0)[0] == 0.0


def test_torque_and_joint_velocity():
    tau = np.zeros((1, 12))
    tau[0, [2, 5]] = (5.0, -3.0)
    assert R.torque(state(joint_torque=tau))[0] == pytest.approx(math.exp(-0.004 * 34.0))
    qd = np.full((1, 12), 2.0)
    assert R.joint_velocity(state(joint_vel=qd))[0] == pytest.approx(math.exp(-0.032 * 48.0))


def test_body_and_foot_contact():
    assert R.body_contact(state())[0] == 1.0
    assert R.body_contact(state(body_contact=[True]))[0] == 0.0
    assert R.foot_contact(state())[0] == 1.0
    assert R.foot_contact(state(foot_contact=[[False, False, True, False]]))[0] == 1.0
    assert R.foot_contact(state(foot_contact=np.zeros((1, 4), bool)))[0] == 0.0


def test_foot_placement_gait_uses_the_floor_plane():
    s = state()
    assert R.foot_placement_gait(s)[0] == pytest.approx(1.0)
    shifted = state(base_pos=[[0.1, 0.0, 0.25]])
    assert R.foot_placement_gait(shifted)[0] == pytest.approx(math.exp(-51.16 * 0.01))


def test_foot_placement_recovery_is_in_the_base_frame():
    s = state()
    nominal = s.foot_pos[0] - s.base_pos[0]
    assert R.foot_placement_recovery(s, nominal)[0] == pytest.approx(1.0)
    # rotate the whole robot by 90 deg yaw: feet in the base frame do not change
    rot = yawed(math.pi / 2)
    feet = s.base_pos[:, None] + np.einsum("nij,nkj->nki", rot, s.foot_pos - s.base_pos[:, None])
    assert R.foot_placement_recovery(state(base_rot=rot, foot_pos=feet), nominal)[0] == pytest.approx(1.0)
    off = nominal.copy()
    off[0, 2] += 0.1
    assert R.foot_placement_recovery(s, off)[0] == pytest.approx(math.exp(-51.16 * 0.01))


def test_swing_and_stance():
    feet = state().foot_pos.copy()
    vel = np.zeros((1, 4, 3))
    assert R.swing_stance(state(), 0.08)[0] == 1.0  # feet at rest: any height is fine
    feet[0, 0, 2] = 0.08
    vel[0, 0] = (1.0, 0.0, 0.3)  # a swinging foot at the swing height
    assert R.swing_stance(state(foot_pos=feet, foot_vel=vel), 0.08)[0] == pytest.approx(1.0)
    vel[0, 1] = (0.3, 0.4, 0.0)  # a stance foot slipping at 0.5 m/s, 6 cm below the swing height
    assert R.swing_stance(state(foot_pos=feet, foot_vel=vel), 0.08)[0] == pytest.approx(math.exp(-460.5 * (0.5 * 0.06) ** 2))


def test_yaw_rate():
    assert R.yaw_rate(state(yaw_rate=[0.5]))[0] == pytest.approx(math.exp(-7.47 * 0.25))


def test_reference_contact():
    contact = np.array([[True, False, False, True], [True, True, False, True]])
    desired = np.array([[True, False, False, True], [True, False, False, True]])
    np.testing.assert_array_equal(R.reference_contact(contact, desired), [1.0, 0.0])
    np.testing.assert_array_equal(R.reference_contact(contact, desired, per_foot=True), [1.0, 0.75])


def test_weight_rows_are_table_2():
    row = lambda weights: [weights[name] for name in R.TERM_NAMES]
    assert row(R.RECOVERY_WEIGHTS) == [0.189, 0.189, 0.114, 0.076, 0.076, 0.083, 0.083, 0.189, 0, 0, 0, 0]  # + action rate (not in Table 2)
    assert row(R.GAIT_WEIGHTS) == [0.068, 0.068, 0.170, 0.017, 0.017, 0.048, 0, 0.034, 0.034, 0.068, 0.476, 0]


def test_weighted_sum_applies_weights_by_name():
    order = ("torque", "velocity", "height")
    terms = {"height": np.array([1.0, 0.5]), "torque": np.array([0.2, 0.0]), "velocity": np.array([9.0, 9.0])}
    table = np.array([terms[name] for name in order])   # rows are the terms in `order`
    np.testing.assert_allclose(R.WeightedSum({"height": 2.0, "torque": 10.0}, order)(table), [4.0, 1.0])
    np.testing.assert_allclose(R.WeightedSum({"height": 0.0}, order)(table), [0.0, 0.0])
    with pytest.raises(KeyError, match="foot_contact"):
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


def test_a_tasks_table_of_terms_is_each_terms_own_value_by_name():
    s, rng = random_state(), np.random.default_rng(1)
    actions, previous, desired = rng.uniform(-1, 1, (3, 12)), rng.uniform(-1, 1, (3, 12)), rng.uniform(size=(3, 4)) > 0.5
    target, yaw_target, nominal = np.array([0.8, 0.0, 0.0]), rng.normal(size=3), rng.normal(scale=0.2, size=(4, 3))
    shared = {"orientation": R.orientation(s), "height": R.height(s, 0.25), "torque": R.torque(s),
              "joint_velocity": R.joint_velocity(s), "body_contact": R.body_contact(s), "foot_contact": R.foot_contact(s),
              "swing_stance": R.swing_stance(s, 0.08), "yaw_rate": R.yaw_rate(s, yaw_target),
              "action_rate": R.action_rate(actions, previous)}
    gait = {**shared, "velocity": np.exp(-5.0 * R.velocity_tracking.error(s, target)),
            "foot_placement": R.foot_placement_gait(s), "reference_contact": R.reference_contact(s.foot_contact, desired)}
    recovery = {**shared, "velocity": R.velocity_maximizing(s, 4.0),
                "foot_placement": R.foot_placement_recovery(s, nominal), "reference_contact": np.zeros(3)}
    state_arrays = (s.gravity_base, s.base_pos, s.base_rot, s.lin_vel_world, s.joint_torque, s.joint_vel, s.foot_pos,
                    s.foot_vel, s.foot_contact, s.body_contact, s.yaw_rate, actions, previous)
    for expected, table in (
            (gait, R.skill_terms(*state_arrays, desired, None, target, yaw_target, 0.25, 0.08, 4.0, -5.0, False)),
            (recovery, R.skill_terms(*state_arrays, None, nominal, None, yaw_target, 0.25, 0.08, 4.0, -5.0, False))):
        for name, row in zip(R.TERM_NAMES, table):
            np.testing.assert_allclose(row, expected[name], rtol=1e-12, atol=1e-15, err_msg=name)
    per_foot = R.skill_terms(*state_arrays, desired, None, target, yaw_target, 0.25, 0.08, 4.0, -5.0, True)
    np.testing.assert_allclose(per_foot[R.TERM_NAMES.index("reference_contact")],
                               R.reference_contact(s.foot_contact, desired, per_foot=True))
    rest = R.rest_terms(s.gravity_base, s.base_pos, s.joint_torque, s.joint_vel, s.foot_pos, s.foot_vel, s.foot_contact,
                        s.body_contact, 0.25, 0.08)
    for name, row in zip(R.REST_TERM_NAMES, rest):
        np.testing.assert_allclose(row, gait[name], rtol=1e-12, atol=1e-15, err_msg=name)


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
