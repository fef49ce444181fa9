"""Left-right mirror symmetry (`tasks.symmetry`): the maps, and that a mirrored transition is one
the simulator produces, with the same reward."""
import mujoco
import numpy as np
import pytest

from skillswitch.errors import SkillswitchError
from skillswitch.gaits import pattern
from skillswitch.learn.train import SkillTrainee, run_config
from skillswitch.tasks.config import task_config
from skillswitch.tasks.skills import SkillTask
from skillswitch.tasks.symmetry import JOINT_MIRROR, mirror_rows, mirror_shift, observation_mirror


@pytest.mark.parametrize("gait, shift", [("trot", 0.5), ("pace", 0.5), ("bound", 0.0), ("gallop", None),
                                         ("rotary_gallop", None)])
def test_a_patterns_mirror_shift(gait, shift):
    assert mirror_shift(pattern(gait)) == shift


@pytest.mark.parametrize("skill", ["recovery", "trot", "pace", "bound"])
def test_the_observation_mirror_is_an_involution(skill):
    turning = {} if skill == "recovery" else {"yaw_rate_command_range": (-1.0, 1.0)}
    task = SkillTask(task_config(skill, observe_previous_action=True, observe_desired_contact=skill != "recovery",
                                 **turning))
    m = observation_mirror(task.layout, task.pattern)
    np.testing.assert_allclose(m @ m, np.eye(task.obs_dim), atol=1e-12)
    np.testing.assert_array_equal(JOINT_MIRROR @ JOINT_MIRROR, np.eye(12))
    assert observation_mirror(SkillTask(task_config("gallop")).layout, pattern("gallop")) is None


def _mirror_world(a: SkillTask, b: SkillTask) -> None:
    """Put task b's robot 0 in the mirror image of task a's (y -> -y), clock, command and last action included."""
    src, dst = a.sim.datas[0], b.sim.datas[0]
    dst.qpos[:3] = src.qpos[:3] * (1, -1, 1)
    dst.qpos[3:7] = src.qpos[3:7] * (1, -1, 1, -1)      # R' = S R S for S = diag(1, -1, 1)
    dst.qpos[7:] = JOINT_MIRROR @ src.qpos[7:]
    dst.qvel[:3] = src.qvel[:3] * (1, -1, 1)            # world-frame linear velocity
    dst.qvel[3:6] = src.qvel[3:6] * (-1, 1, -1)         # body-frame angular velocity: an axial vector
    dst.qvel[6:] = JOINT_MIRROR @ src.qvel[6:]
    for field in ("qacc_warmstart",):                   # the contact solver's start, mirrored like qvel
        v = getattr(src, field)
        getattr(dst, field)[:] = np.concatenate([v[:3] * (1, -1, 1), v[3:6] * (-1, 1, -1), JOINT_MIRROR @ v[6:]])
    dst.ctrl[:] = JOINT_MIRROR @ src.ctrl
    mujoco.mj_forward(b.sim.models[0], dst)
    b.sim._refresh([0])
    s = mirror_shift(a.pattern)
    b.clock.reset([0], a.clock.phase[0] + s)
    b.desired_contact[:] = b.pattern.desired_contact(b.clock.phase)
    b.yaw_rate_command[:] = -a.yaw_rate_command
    b.previous_action[:] = a.previous_action @ JOINT_MIRROR.T
    b.steps[:] = a.steps


@pytest.mark.parametrize("skill", ["trot", "bound"])
def test_a_mirrored_transition_is_the_simulators_with_the_same_reward(skill):
    config = task_config(skill, yaw_rate_command_range=(-1.0, 1.0), observe_previous_action=True,
                         observe_desired_contact=True, friction_range=None)
    a, b = SkillTask(config, seed=1), SkillTask(config, seed=2)
    for task in (a, b):   # the trunk's centre of mass sits 2 mm off the sagittal plane: put it on it
        model = task.sim.models[0]
        model.body_ipos[model.body("trunk").id, 1] = 0.0
    m = observation_mirror(a.layout, a.pattern)
    a.reset()
    b.reset()
    rng = np.random.default_rng(0)
    for _ in range(15):                       # a generic state: moving, tilted, mid-stride
        a.step(rng.uniform(-0.5, 0.5, (1, 12)))
    # sensors after mj_step describe the state before its last integration: read both at the same state
    mujoco.mj_forward(a.sim.models[0], a.sim.datas[0])
    a.sim._refresh([0])
    _mirror_world(a, b)
    np.testing.assert_allclose(b.observe(b.sim.state), a.observe(a.sim.state) @ m.T, atol=1e-5)
    for _ in range(3):
        action = rng.uniform(-0.5, 0.5, (1, 12))
        obs_a, r_a, *_ = a.step(action)
        obs_b, r_b, *_ = b.step(action @ JOINT_MIRROR.T)
        # mirror images to what is left of the model's asymmetry (its trunk's products of inertia)
        np.testing.assert_allclose(obs_b, obs_a @ m.T, atol=0.01)
        np.testing.assert_allclose(r_b, r_a, atol=1e-3)
    assert np.abs(obs_a[0, :9]).max() > 0.1           # not a trivial state at rest


def test_mirror_rows_mirrors_the_first_fraction_of_each_batch_only():
    task = SkillTask(task_config("bound", observe_previous_action=True))
    m = observation_mirror(task.layout, task.pattern)
    rng = np.random.default_rng(0)
    batches = {"obs": rng.normal(size=(2, 8, task.obs_dim)).astype(np.float32),
               "next_obs": rng.normal(size=(2, 8, task.obs_dim)).astype(np.float32),
               "action": rng.uniform(-1, 1, (2, 8, 12)).astype(np.float32), "reward": rng.normal(size=(2, 8))}
    out = mirror_rows(batches, m, 0.5)
    for key, mat in (("obs", m), ("next_obs", m), ("action", JOINT_MIRROR)):
        np.testing.assert_allclose(out[key][:, :4], batches[key][:, :4] @ mat.T, rtol=1e-6)
        np.testing.assert_array_equal(out[key][:, 4:], batches[key][:, 4:])
        assert out[key].dtype == np.float32
    assert out["reward"] is batches["reward"] and not np.shares_memory(out["obs"], batches["obs"])


def test_mirror_augmentation_is_refused_for_a_gait_with_a_lead_leg(tmp_path):
    path = tmp_path / "gallop.yaml"
    path.write_text("train: {mirror_fraction: 0.5}\n")
    with pytest.raises(SkillswitchError, match="the gallop task is not its own mirror image"):
        SkillTrainee(run_config("gallop", path))
    path.write_text("train: {mirror_fraction: 0.5}\n")
    trainee = SkillTrainee(run_config("bound", path))
    assert trainee.obs_mirror.shape == (trainee.task.obs_dim,) * 2
