"""The A1 model against the reference URDF and the issue's facts."""
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from skillswitch.robot import JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, KD, KP, NOMINAL_POSE, TORQUE_LIMIT, load_model
from skillswitch.robot.facts import model_facts

URDF = Path(__file__).resolve().parents[2] / "shared" / "reference" / "a1.urdf"


def test_joint_order_is_fr_fl_rr_rl():
    assert JOINT_NAMES[:3] == ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint")
    assert [n[:2] for n in JOINT_NAMES[::3]] == ["FR", "FL", "RR", "RL"]
    model = load_model()
    assert [model.actuator(i).name for i in range(model.nu)] == [n.removesuffix("_joint") for n in JOINT_NAMES]
    assert [model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)] == list(JOINT_NAMES)


def test_mass_and_ranges_match_reference():
    model = load_model()
    assert abs(model.body_mass.sum() - 12.45) < 0.1
    np.testing.assert_allclose(JOINT_LOWER[:3], [-0.802851455917, -1.0471975512, -2.69653369433])
    np.testing.assert_allclose(JOINT_UPPER[:3], [0.802851455917, 4.18879020479, -0.916297857297])
    np.testing.assert_allclose(NOMINAL_POSE, np.tile([0.0, 0.9, -1.8], 4))
    assert np.all(TORQUE_LIMIT == 33.5) and np.all(KP > 0) and np.all(KD > 0)
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.geom("FR_foot").size[0] == pytest.approx(0.02)


@pytest.mark.skipif(not URDF.exists(), reason="shared/reference/a1.urdf not beside the checkout")
def test_link_masses_and_offsets_match_urdf():
    root = ET.parse(URDF).getroot()
    urdf_mass = {link.get("name"): float(link.find("inertial/mass").get("value"))
                 for link in root.iter("link") if link.find("inertial/mass") is not None}
    joint_xyz = {j.get("name"): np.array(j.find("origin").get("xyz").split(), float) for j in root.iter("joint") if j.find("origin") is not None}
    model = load_model()
    for leg in ("FR", "FL", "RR", "RL"):
        assert model.body(f"{leg}_thigh").mass[0] == pytest.approx(urdf_mass[f"{leg}_upper"])
        assert model.body(f"{leg}_calf").mass[0] == pytest.approx(urdf_mass[f"{leg}_lower"])
        assert model.body(f"{leg}_foot").mass[0] == pytest.approx(urdf_mass[f"{leg}_toe"])
        np.testing.assert_allclose(model.body(f"{leg}_hip").pos, joint_xyz[f"{leg}_hip_joint"])
        np.testing.assert_allclose(model.body(f"{leg}_thigh").pos, joint_xyz[f"{leg}_upper_joint"])
        np.testing.assert_allclose(model.body(f"{leg}_calf").pos, joint_xyz[f"{leg}_lower_joint"])
    assert model.body_mass.sum() == pytest.approx(sum(urdf_mass.values()), abs=0.01)


def test_position_actuators_compute_the_pd_law():
    """tau = Kp (qhat - q) - Kd qdot, clamped to the torque limit."""
    model = load_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[2] = 1.0  # in the air: no contacts
    data.qvel[6:] = np.linspace(-2, 2, 12)
    data.ctrl[:] = NOMINAL_POSE + np.linspace(-0.3, 0.3, 12)
    mujoco.mj_forward(model, data)
    expected = np.clip(KP * (data.ctrl - data.qpos[7:]) - KD * data.qvel[6:], -TORQUE_LIMIT, TORQUE_LIMIT)
    np.testing.assert_allclose(data.actuator_force, expected, atol=1e-9)
    data.ctrl[:] = JOINT_UPPER  # far away: clamped at the limit
    data.qvel[:] = 0
    mujoco.mj_forward(model, data)
    assert np.abs(data.actuator_force).max() == pytest.approx(33.5)


def test_model_facts_standing_height():
    facts = model_facts()
    assert abs(facts["total_mass_kg"] - 12.45) < 0.1
    assert 0.24 <= facts["standing_height_m"] <= 0.30
    assert facts["joint_names"] == list(JOINT_NAMES)
    assert (facts["control_hz"], facts["physics_hz"]) == (25, 1000)


def test_info_cli_prints_json():
    out = subprocess.run([sys.executable, "-m", "skillswitch.cli", "info", "--json"],
                         capture_output=True, text=True, check=True).stdout
    facts = json.loads(out)
    assert set(facts) >= {"total_mass_kg", "joint_names", "nominal_pose", "standing_height_m", "control_hz", "physics_hz"}
