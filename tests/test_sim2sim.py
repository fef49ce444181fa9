"""The PyBullet A1 (pybullet_data's URDF) against ours in MuJoCo, and a shipped trot in it."""
import sys
from pathlib import Path

import numpy as np
import pytest

from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.sim2sim import sim2sim
from skillswitch.robot.constants import GRAVITY, NOMINAL_POSE, TORQUE_LIMIT
from skillswitch.sim.physics import A1Batch

pytest.importorskip("pybullet", reason="pybullet is not installed (pip install 'skillswitch[sim2sim]')")
from skillswitch.sim.pybullet_a1 import PyBulletA1Batch  # noqa: E402  (needs pybullet)

SHIPPED = Path(__file__).resolve().parents[1] / "policies"
HOLD_STEPS = 50   # 2 s at the policy rate: PyBullet's robot rocks for about 2 s after a reset, MuJoCo's 1 s


@pytest.fixture(scope="module")
def pair():
    mujoco, bullet = A1Batch(2), PyBulletA1Batch(2)
    yield mujoco, bullet
    bullet.close()


def test_standing_snapshot_agrees_with_mujoco(pair):
    """Same kinematics, joint order, signs and frames: a standing robot reads the same, to 1e-6."""
    mujoco, bullet = pair
    assert bullet.stand_height == pytest.approx(mujoco.stand_height, abs=1e-6)
    for sim in pair:   # joint noise of 0.3 rad tells swapped joints or signs apart
        sim.reset_standing([0, 1], np.random.default_rng(7), joint_noise=0.3)
    a, b = mujoco.state, bullet.state
    for field in ("base_pos", "base_rot", "gravity_base", "joint_pos", "foot_pos", "lin_vel_heading"):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field), atol=1e-6, err_msg=field)
    assert np.abs(a.joint_pos - NOMINAL_POSE).max() > 0.2
    assert float(bullet.models[0].body_mass.sum()) == pytest.approx(float(mujoco.models[0].body_mass.sum()), abs=1e-9)


def test_pd_holds_the_nominal_pose(pair):
    """Our PD in PyBullet stands the robot: after 2 s on the nominal targets it rests on four feet,
    carrying its weight, near MuJoCo's stance (the contact models differ by millimetres)."""
    for sim in pair:
        sim.reset_standing([0, 1], np.random.default_rng(0), joint_noise=0.0)
        for _ in range(HOLD_STEPS):
            sim.step(np.tile(NOMINAL_POSE, (2, 1)))
    a, b = pair[0].state, pair[1].state
    assert b.foot_contact.all() and not b.body_contact.any()
    assert b.foot_force.sum(axis=1) == pytest.approx(12.458 * GRAVITY, rel=0.03)
    assert np.abs(b.joint_pos - NOMINAL_POSE).max() < 0.1
    assert np.abs(b.joint_torque).max() < 0.3 * TORQUE_LIMIT[0]
    assert np.abs(b.lin_vel_world).max() < 0.01   # 2.8 mm/s measured
    assert np.rad2deg(b.tilt).max() < 1.0
    assert np.abs(b.base_pos[:, 2] - a.base_pos[:, 2]).max() < 0.01
    assert np.abs(b.foot_pos - a.foot_pos).max() < 0.015


def test_shipped_trot_trots_in_pybullet():
    result = sim2sim(SHIPPED / "trot", "pybullet", episodes=2, seed=5000)
    assert result["simulator"] == "pybullet" and result["kind"] == "expert" and result["episodes"] == 2
    assert np.isfinite([result[k] for k in ("mean_forward_speed", "mean_episode_return", "contact_match")]).all()
    assert result["fall_rate"] == 0.0
    assert 0.5 < result["mean_forward_speed"] < 1.0   # target 0.8 m/s; MuJoCo 0.75, PyBullet 0.65 (10 episodes)
    assert result["contact_match"] > 0.7 and result["gait"] == "trot"


def test_user_errors_are_one_line(monkeypatch):
    with pytest.raises(SkillswitchError, match="unknown simulator 'gazebo'"):
        sim2sim(SHIPPED / "trot", "gazebo")
    monkeypatch.setitem(sys.modules, "pybullet", None)   # as if not installed
    with pytest.raises(SkillswitchError, match=r"needs the pybullet package"):
        PyBulletA1Batch(1)
