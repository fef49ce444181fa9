"""The velocity estimator, leg odometry and the sensor model."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from skillswitch.cli import main
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.rollout import evaluation_config
from skillswitch.policies.estimator import load_estimator
from skillswitch.policies.saved import load_policy
from skillswitch.robot.constants import NOMINAL_POSE
from skillswitch.sim.odometry import LegOdometry, heading_from_base
from skillswitch.tasks.goal import GoalTask, goal_config
from skillswitch.tasks.layout import ESTIMATOR_LAYOUT, STATE_BLOCKS, write_estimator_input
from skillswitch.tasks.sensors import DEFAULT_NOISE, SensedTask, SensorConfig, sensor_config
from skillswitch.tasks.skills import SkillTask

POLICIES = Path(__file__).resolve().parents[1] / "policies"
SMALL = {"pairs": 2400, "robots": 4, "validation_robots": 1, "epochs": 10, "hidden": [64, 64], "batch_size": 256}


def trot_task(num=2, seed=1):
    return SkillTask(evaluation_config(load_policy(POLICIES / "trot"), "trot"), num, seed)


def test_estimator_input_is_the_papers_66_values_named_after_the_state_blocks():
    assert ESTIMATOR_LAYOUT.dim == 66
    state = [name for name, _ in STATE_BLOCKS if name != "lin_vel_heading"]
    assert ESTIMATOR_LAYOUT.names == tuple(f"{n}{s}" for n in state for s in ("", "_prev1", "_prev2")) + ("joint_vel",)
    task = SensedTask(trot_task())
    policy = load_policy(POLICIES / "trot")
    obs = task.reset()
    for _ in range(3):
        obs = task.step(policy.act(obs))[0]
    x = task.estimator_input()
    h = task.history
    assert np.array_equal(x[:, ESTIMATOR_LAYOUT.slice("gravity_base_prev2")], h[2].gravity_base.astype(np.float32))
    assert np.array_equal(x[:, ESTIMATOR_LAYOUT.slice("joint_pos_minus_nominal_prev1")],
                          (h[1].joint_pos - NOMINAL_POSE).astype(np.float32))
    assert not np.array_equal(h[0].joint_pos, h[1].joint_pos)
    y = np.empty_like(x)
    write_estimator_input(y, h)
    assert np.array_equal(x, y)


@pytest.mark.parametrize("kind", ["skill", "goal"])
def test_exact_sensors_observe_bit_for_bit_what_the_task_does(kind):
    policy = load_policy(POLICIES / "trot")

    def make():
        return trot_task(3, 5) if kind == "skill" else GoalTask(goal_config(), 3, 5)
    bare, sensed = make(), SensedTask(make(), SensorConfig())
    a, b = bare.reset(), sensed.reset()
    for t in range(12):
        assert np.array_equal(a, b), t
        act = policy.act(a[:, :policy.metadata["obs_dim"]]) if kind == "skill" else np.zeros((3, 12))
        a, b = bare.step(act)[0], sensed.step(act)[0]
        if t == 5:   # a new episode for one robot
            a, b = bare.reset([1]), sensed.reset([1])


def test_noise_bias_and_delay_do_what_they_say():
    zero = np.zeros((2, 12))
    noisy = SensedTask(trot_task(), DEFAULT_NOISE, seed=0)
    bare = trot_task()
    a, b = bare.reset(), noisy.reset()
    layout = bare.layout
    assert not np.array_equal(a[:, layout.slice("ang_vel_base")], b[:, layout.slice("ang_vel_base")])
    assert np.array_equal(a[:, layout.slice("lin_vel_heading")], b[:, layout.slice("lin_vel_heading")])
    assert np.array_equal(a[:, layout.slice("phase_sin_cos")], b[:, layout.slice("phase_sin_cos")])
    # the gyro bias is held for the episode: its mean error over many steps is the bias
    errors = []
    for _ in range(40):
        noisy.step(zero)
        errors.append(noisy.history[0].ang_vel_base - noisy.task.sim.state.ang_vel_base)
    assert np.abs(np.mean(errors, axis=0) - noisy.bias).max() < 0.03
    assert np.std(errors, axis=0).mean() == pytest.approx(DEFAULT_NOISE.gyro_noise, rel=0.3)
    # one step of delay: the policy sees the previous snapshot
    delayed = SensedTask(trot_task(), SensorConfig(delay_steps=1))
    bare = trot_task()
    a, b = bare.reset(), delayed.reset()
    for _ in range(5):
        previous = a
        a, b = bare.step(zero)[0], delayed.step(zero)[0]
    assert np.array_equal(b[:, layout.slice("joint_pos_minus_nominal")], previous[:, layout.slice("joint_pos_minus_nominal")])


def test_sensor_noise_presets_files_and_bad_values(tmp_path, capsys):
    assert sensor_config("none").exact and sensor_config("default") == DEFAULT_NOISE
    path = tmp_path / "noise.yaml"
    path.write_text("gyro_noise: 0.1\ndelay_steps: 1\n")
    assert sensor_config(str(path)) == SensorConfig(gyro_noise=0.1, delay_steps=1)
    path.write_text("gyro_noise: -1\n")
    with pytest.raises(SkillswitchError, match="gyro_noise"):
        sensor_config(str(path))
    assert main(["eval", "trot", "--policy", str(POLICIES / "trot"), "--sensor-noise", "loud"]) == 2
    assert capsys.readouterr().err.strip() == ("skillswitch: error: sensor noise 'loud' is neither none nor default nor "
                                               "a YAML file")


def test_odometry_of_a_standing_robot_is_zero_and_of_a_trotting_one_follows_the_truth():
    task = trot_task(1)
    task.reset()
    for _ in range(25):
        s = task.sim.step(NOMINAL_POSE[None])
    assert np.abs(LegOdometry(1)(s)).max() < 0.01
    policy = load_policy(POLICIES / "trot")
    task, odometry = trot_task(2), LegOdometry(2)
    obs, errors, speed = task.reset(), [], []
    for t in range(50):
        obs = task.step(policy.act(obs))[0]
        s = task.sim.state
        v_base = np.einsum("nji,nj->ni", s.base_rot, s.lin_vel_world)
        np.testing.assert_allclose(heading_from_base(v_base, s.gravity_base), s.lin_vel_heading, atol=1e-9)
        if t >= 10:
            errors.append(odometry(s)[:, 0] - s.lin_vel_heading[:, 0])
            speed.append(s.lin_vel_heading[:, 0])
    assert np.mean(speed) > 0.5
    assert abs(np.mean(errors)) < 0.1 and np.sqrt(np.mean(np.square(errors))) < 0.4


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("estimator")
    config = root / "small.yaml"
    config.write_text(yaml.safe_dump({"train": SMALL}))
    assert main(["train-estimator", "--policies", str(POLICIES), "--config", str(config), "--out", str(root / "run"),
                 "--quiet"]) == 0
    return root


def test_train_estimator_ships_an_estimator_that_beats_predicting_zero(trained):
    run = trained / "run"
    estimator = load_estimator(run)
    meta = estimator.metadata
    assert meta["data"]["pairs"] >= SMALL["pairs"] and set(meta["data"]["policies"]) == {
        "recovery", "trot", "pace", "bound", "gallop", "multiskill"}
    assert meta["data"]["policies"]["trot"]["sha256"] == json.loads(
        (POLICIES / "multiskill" / "multiskill.json").read_text())["experts"]["trot"]["sha256"]
    for name in ("trot", "gallop", "multiskill"):
        pairs = np.load(run / "pairs" / f"{name}.npz")
        val = pairs["validation"]
        truth = pairs["y"][val]
        zero_rmse = np.sqrt(np.mean(truth[:, 0] ** 2))
        assert meta["validation_rmse"][name][0] == pytest.approx(
            np.sqrt(np.mean((estimator(pairs["x"][val])[:, 0] - truth[:, 0]) ** 2)), rel=1e-5)
        assert meta["validation_rmse"][name][0] < 0.6 * zero_rmse, name
    assert (run / "config.yaml").is_file() and list((run / "tb").glob("events.*"))
    assert len(run.joinpath("metrics.jsonl").read_text().splitlines()) == SMALL["epochs"]


def test_resume_continues_from_the_pairs_and_the_last_epoch_exactly(trained):
    run, again = trained / "run", trained / "again"
    again.mkdir()
    for name in ("config.yaml", "pairs", "checkpoint", "metrics.jsonl"):
        (shutil.copytree if (run / name).is_dir() else shutil.copy)(run / name, again / name)
    (again / "checkpoint" / "latest").write_text(f"epoch-{SMALL['epochs'] - 1:05d}")   # as if stopped an epoch early
    assert main(["train-estimator", "--out", str(again), "--resume", "--quiet"]) == 0
    a, b = np.load(run / "estimator.npz"), np.load(again / "estimator.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    assert len(again.joinpath("metrics.jsonl").read_text().splitlines()) == SMALL["epochs"]
    assert main(["train-estimator", "--policies", str(POLICIES), "--out", str(again), "--quiet"]) == 2


def test_eval_estimator_reports_every_gait_against_odometry(trained, capsys):
    assert main(["eval", "estimator", "--policy", str(trained / "run"), "--experts", str(POLICIES), "--episodes", "1",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["gaits"]) == {"recovery", "trot", "pace", "bound", "gallop", "multiskill"}
    for gait in result["gaits"].values():
        assert all(len(gait[k]) == 3 and all(v >= 0 for v in gait[k]) for k in ("rmse", "odometry_rmse", "max_abs_error"))
        assert gait["max_abs_error"][0] >= gait["rmse"][0]
    assert result["gaits"]["trot"]["rmse"][0] < 0.3


def test_closed_loop_observes_the_estimate(trained):
    estimator = load_estimator(trained / "run")
    task = SensedTask(trot_task(), DEFAULT_NOISE, estimator, seed=0)
    policy = load_policy(POLICIES / "trot")
    obs = task.reset()
    for _ in range(5):
        obs = task.step(policy.act(obs))[0]
    np.testing.assert_allclose(obs[:, task.layout.slice("lin_vel_heading")], estimator(task.estimator_input()), rtol=1e-6)
    assert not np.allclose(obs[:, task.layout.slice("lin_vel_heading")], task.sim.state.lin_vel_heading)


@pytest.mark.parametrize("argv, says", [
    (["eval", "estimator", "--policy", str(POLICIES / "trot")], "velocity estimator not found"),
    (["eval", "trot", "--policy", str(POLICIES / "trot"), "--velocity", "estimated", "--estimator", "nowhere"],
     "velocity estimator not found"),
    (["train-estimator", "--resume", "--out", "nowhere-at-all"], "--policies is required"),
])
def test_bad_estimator_input_is_one_line(argv, says, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1
