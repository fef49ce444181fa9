"""Batched physics: the RobotState snapshot, resets, pushes and friction."""
import mujoco
import numpy as np
import pytest

from skillswitch.errors import SkillswitchError
from skillswitch.robot import KD, KP, NOMINAL_POSE, TORQUE_LIMIT
from skillswitch.sim import A1Batch


def stand(sim, seconds=1.0):
    for _ in range(int(seconds * 25)):
        state = sim.step(np.tile(NOMINAL_POSE, (sim.num, 1)))
    return state


def test_standing_state_shapes_and_values():
    sim = A1Batch(3)
    s = stand(sim)
    assert s.base_pos.shape == (3, 3) and s.base_rot.shape == (3, 3, 3)
    assert s.foot_pos.shape == (3, 4, 3) and s.joint_torque.shape == (3, 12)
    np.testing.assert_allclose(s.gravity_base, [[0, 0, -1]] * 3, atol=0.02)
    np.testing.assert_allclose(s.rpy[:, :2], 0.0, atol=0.02)
    assert s.foot_contact.all() and not s.body_contact.any()
    # the four feet carry the robot's weight
    np.testing.assert_allclose(s.foot_force.sum(axis=1), 12.458 * 9.81, rtol=0.05)
    np.testing.assert_allclose(s.foot_pos[:, :, 2], 0.02, atol=0.005)
    assert np.all(np.abs(s.lin_vel_world) < 0.05)


def test_snapshot_torque_is_the_pd_law_at_the_same_instant():
    sim = A1Batch(1)
    stand(sim, 0.4)
    target = NOMINAL_POSE + 0.2
    s = sim.step(target[None])
    expected = np.clip(KP * (target - s.joint_pos[0]) - KD * s.joint_vel[0], -TORQUE_LIMIT, TORQUE_LIMIT)
    np.testing.assert_allclose(s.joint_torque[0], expected, atol=1e-6)


def test_frames_of_a_yawed_moving_robot():
    sim = A1Batch(1)
    model, data = sim.models[0], sim.datas[0]
    yaw = np.deg2rad(90.0)
    data.qpos[2] = 1.0
    data.qpos[3:7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    data.qvel[:3] = (0.0, 2.0, 0.0)   # world +y = the robot's forward
    data.qvel[3:6] = (0.0, 0.0, 0.5)  # base-frame yaw rate
    mujoco.mj_forward(model, data)
    s = sim._refresh([0])
    np.testing.assert_allclose(s.lin_vel_heading[0], [2.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(s.rpy[0], [0.0, 0.0, yaw], atol=1e-9)
    np.testing.assert_allclose(s.yaw_rate[0], 0.5, atol=1e-9)
    np.testing.assert_allclose(s.gravity_base[0], [0, 0, -1], atol=1e-9)
    assert not s.foot_contact.any() and not s.body_contact.any()


def test_frames_of_a_tilted_spinning_robot_match_its_rotation():
    """Gravity, yaw rate and heading velocity (read from sensors or a complex product) against
    the same quantities computed from the base rotation by hand."""
    sim = A1Batch(1)
    model, data = sim.models[0], sim.datas[0]
    q = np.array([0.9, 0.2, -0.3, 0.25])
    data.qpos[2] = 1.0
    data.qpos[3:7] = q / np.linalg.norm(q)
    data.qvel[:3] = (0.7, -1.1, 0.3)
    data.qvel[3:6] = (0.4, -0.6, 0.9)   # base frame
    mujoco.mj_forward(model, data)
    s = sim._refresh([0])
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, data.qpos[3:7])
    rot = rot.reshape(3, 3)
    np.testing.assert_allclose(s.base_rot[0], rot, atol=1e-9)
    np.testing.assert_allclose(s.gravity_base[0], rot.T @ [0.0, 0.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(s.yaw_rate[0], (rot @ data.qvel[3:6])[2], atol=1e-9)
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    heading = np.array([[np.cos(yaw), np.sin(yaw), 0.0], [-np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(s.lin_vel_heading[0], heading @ data.qvel[:3], atol=1e-9)
    assert abs(s.gravity_base[0, 2] + 1.0) > 0.1 and abs(s.lin_vel_heading[0, 1]) > 0.1   # not a trivial pose


def test_fallen_reset_starts_on_the_ground():
    sim = A1Batch(4)
    rng = np.random.default_rng(0)
    for _ in range(3):
        s = sim.reset_fallen(np.arange(4), rng)
        upright_standing = (np.rad2deg(s.tilt) < 30) & (s.base_pos[:, 2] > 0.2)
        assert not upright_standing.any()
        assert np.all(s.base_pos[:, 2] < 0.3)
        # something other than the feet rests on the floor, or the trunk is tipped over
        assert np.all(s.body_contact | (np.rad2deg(s.tilt) > 45))


def test_standing_reset_noise_and_independence():
    sim = A1Batch(2)
    rng = np.random.default_rng(1)
    sim.reset_fallen([0], rng)
    s = sim.reset_standing([1], rng, joint_noise=0.1)
    assert s.base_pos[0, 2] < 0.3 and s.base_pos[1, 2] == pytest.approx(sim.stand_height)
    dev = np.abs(s.joint_pos[1] - NOMINAL_POSE)
    assert dev.max() <= 0.1 + 1e-9 and dev.max() > 0.01


def test_push_moves_only_the_pushed_robot():
    sim = A1Batch(2)
    stand(sim, 0.4)
    sim.push([1], [150.0, 0.0, 0.0], duration_s=0.1)
    for _ in range(4):
        s = sim.step(np.tile(NOMINAL_POSE, (2, 1)))
    assert abs(s.lin_vel_world[0, 0]) < 0.05
    assert s.lin_vel_world[1, 0] > 0.3


def test_friction_is_per_robot_and_validated():
    sim = A1Batch(2, friction=[0.5, 1.0])
    np.testing.assert_allclose(sim.friction(), [0.5, 1.0])
    with pytest.raises(SkillswitchError, match="friction must be > 0"):
        sim.set_friction([0], -0.1)


@pytest.mark.parametrize("duration_s", [0.1, 0.04, 0.013])
def test_push_delivers_its_impulse_exactly(duration_s):
    """In the air (no contacts), a push of F newtons for t seconds adds F t / m to the velocity."""
    sim = A1Batch(1)
    data = sim.datas[0]
    data.qpos[2] = 3.0
    mujoco.mj_forward(sim.models[0], data)
    sim.push([0], [100.0, 0.0, 0.0], duration_s=duration_s)
    for _ in range(4):
        sim.step(NOMINAL_POSE[None])
    model = sim.models[0]
    mujoco.mj_forward(model, data)
    mujoco.mj_subtreeVel(model, data)
    com_velocity_x = data.subtree_linvel[model.body("trunk").id, 0]
    assert com_velocity_x == pytest.approx(100.0 * duration_s / model.body_mass.sum(), rel=1e-3)
    assert not data.xfrc_applied.any()


def test_payload_changes_the_weight_on_the_feet():
    sim = A1Batch(2)
    sim.set_payload([1], 2.0)
    s = stand(sim)
    np.testing.assert_allclose(s.foot_force[1].sum() - s.foot_force[0].sum(), 2.0 * 9.81, rtol=0.1)
    with pytest.raises(SkillswitchError, match="payload"):
        sim.set_payload([0], -10.0)
