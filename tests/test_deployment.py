"""Deployment conditions (tasks.deployment): action latency and delay in the physics, the model
randomization in each robot's own model, their draws, the configs, the eval / robustness commands, and a
recipe training through the sensors on the estimated velocity."""
import copy
import dataclasses
import json
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest

from skillswitch.cli import main
from skillswitch.config import to_dict
from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import NOMINAL_POSE, SUBSTEPS
from skillswitch.sim.physics import A1Batch
from skillswitch.sim.variation import NOMINAL as NOMINAL_VARIATION
from skillswitch.sim.variation import ModelVariation
from skillswitch.tasks import GoalTask, SkillTask, goal_config, task_config
from skillswitch.tasks.deployment import DEPLOY, NOMINAL, deployment_config, latency_range, preset_name
from skillswitch.tasks.skills import policy_metadata

POLICIES = Path(__file__).resolve().parents[1] / "policies"
CROUCH = NOMINAL_POSE + np.tile([0.0, 0.4, -0.5], 4)   # a target far enough from the pose that the PD works hard


def _stepped_by_hand(sim: A1Batch, old: np.ndarray, new: np.ndarray,
                     latency: int) -> tuple[np.ndarray, mujoco.MjData]:
    """Robot 0's policy step simulated directly in MuJoCo on a copy of its data: `latency` physics steps on the
    `old` targets, then the rest on `new`.  Returns the joint positions the snapshot reports (its sensors are
    evaluated at the start of the last physics step, so after SUBSTEPS - 1 steps) and the data at the end."""
    model, data = sim.models[0], copy.copy(sim.datas[0])
    data.ctrl[:] = old
    if latency:
        mujoco.mj_step(model, data, nstep=latency)
    data.ctrl[:] = new
    mujoco.mj_step(model, data, nstep=SUBSTEPS - 1 - latency)
    sensed = data.qpos[7:].copy()
    mujoco.mj_step(model, data)
    return sensed, data


def test_latency_holds_the_previous_targets_for_k_physics_steps():
    ends = {}
    for latency in (0, 15, 30):
        sim = A1Batch(1)
        sim.set_action_delay(0, latency, False)
        sensed, expected = _stepped_by_hand(sim, sim.datas[0].ctrl.copy(), CROUCH, latency)
        ends[latency] = sim.step(CROUCH[None]).joint_pos[0].copy()
        np.testing.assert_array_equal(ends[latency], sensed)
        np.testing.assert_array_equal(sim.datas[0].qpos, expected.qpos)
        np.testing.assert_array_equal(sim.datas[0].qvel, expected.qvel)
        # the PD has the new targets at the end of the step, and holds them through the next
        np.testing.assert_array_equal(sim.datas[0].ctrl, CROUCH)
    # the later the targets arrive, the less far the thighs have moved towards them
    moved = {k: np.abs(q - NOMINAL_POSE)[1::3].sum() for k, q in ends.items()}
    assert moved[0] > moved[15] > moved[30] > 0


def test_a_late_robot_gets_the_previous_steps_targets_and_a_reset_starts_it_afresh():
    late, reference = A1Batch(1), A1Batch(1)
    late.set_action_delay(0, 0, True)
    first = late.step(CROUCH[None]).joint_pos[0].copy()
    np.testing.assert_array_equal(first, reference.step(NOMINAL_POSE[None]).joint_pos[0])
    second = late.step(NOMINAL_POSE[None]).joint_pos[0].copy()
    np.testing.assert_array_equal(second, reference.step(CROUCH[None]).joint_pos[0])
    rng = np.random.default_rng(0)
    late.reset_standing(0, rng, joint_noise=0.0)
    late.step(CROUCH[None])
    np.testing.assert_array_equal(late.datas[0].ctrl, NOMINAL_POSE)   # the standing targets, not CROUCH


def test_no_delay_and_the_nominal_variation_are_todays_simulation_bit_for_bit():
    today, delayed = A1Batch(2), A1Batch(2)
    delayed.set_action_delay([0, 1], 0, False)
    variation = ModelVariation(delayed.models[0])
    for model in delayed.models:
        variation.apply(model, NOMINAL_VARIATION)
    rng = np.random.default_rng(4)
    for _ in range(5):
        targets = NOMINAL_POSE + rng.uniform(-0.3, 0.3, (2, 12))
        a, b = today.step(targets), delayed.step(targets)
        np.testing.assert_array_equal(a.joint_pos, b.joint_pos)
        np.testing.assert_array_equal(a.joint_torque, b.joint_torque)
    for name in ("dof_damping", "dof_frictionloss", "dof_armature", "body_mass", "body_inertia", "body_ipos",
                 "actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "geom_solref", "geom_friction"):
        np.testing.assert_array_equal(getattr(today.models[0], name), getattr(delayed.models[0], name), err_msg=name)


def test_the_nominal_conditions_draw_nothing_and_leave_the_tasks_random_stream_alone():
    default, nominal = SkillTask(task_config("trot"), num=2, seed=5), SkillTask(task_config("trot", deployment="none"),
                                                                                    num=2, seed=5)
    assert default.deployment is None and nominal.deployment is None
    np.testing.assert_array_equal(default.reset(), nominal.reset())
    # drawing conditions does not move the task's own stream either: the same starts and clock phases
    deployed = SkillTask(task_config("trot", deployment="deploy"), num=2, seed=5)
    deployed.reset()
    np.testing.assert_array_equal(deployed.clock.phase, default.clock.phase)


JOINT_DOFS, LINKS = slice(6, None), slice(1, None)   # past the free joint's dofs, and the world body


def _within(values: np.ndarray, lo: float, hi: float) -> bool:
    return bool(np.all((values >= lo) & (values <= hi)))


def test_each_randomized_quantity_lands_in_its_robots_model_within_its_range_and_differs():
    task = SkillTask(task_config("trot", deployment="deploy"), num=4, seed=11)
    nominal = A1Batch(1).models[0]
    task.reset()
    first = copy.deepcopy(task.deployment.drawn)
    for m in task.sim.models:
        assert _within(m.dof_damping[JOINT_DOFS] - nominal.dof_damping[JOINT_DOFS], 0.0, 0.5)
        assert _within(m.dof_frictionloss[JOINT_DOFS] / nominal.dof_frictionloss[JOINT_DOFS], 0.9, 1.1)
        assert _within(m.dof_armature[JOINT_DOFS] - nominal.dof_armature[JOINT_DOFS], 0.0, 0.01)
        assert _within(m.body_mass[LINKS] / nominal.body_mass[LINKS], 0.9, 1.1)
        shift = m.body_ipos[1] - nominal.body_ipos[1]
        assert np.linalg.norm(shift) <= 0.03 + 1e-12 and shift[2] == 0
        kp = m.actuator_gainprm[:, 0] / nominal.actuator_gainprm[:, 0]
        assert np.all((kp >= 0.8) & (kp <= 1.2))
        np.testing.assert_allclose(m.actuator_biasprm[:, 1], -m.actuator_gainprm[:, 0])
        kd = m.actuator_biasprm[:, 2] / nominal.actuator_biasprm[:, 2]
        assert np.all((kd >= 0.8) & (kd <= 1.2))
        torque = m.actuator_forcerange[:, 1] / nominal.actuator_forcerange[:, 1]
        assert np.all((torque >= 0.7) & (torque <= 1.0))
        offset = m.actuator_biasprm[:, 0] / m.actuator_gainprm[:, 0]
        assert np.all(np.abs(offset) <= 0.05) and np.any(offset != 0)
        assert np.all((m.geom_solref[:, 0] >= 0.02) & (m.geom_solref[:, 0] <= 0.04))
    friction = task.sim.friction()
    assert np.all((friction >= 0.4) & (friction <= 1.25))
    assert np.all((first["latency_steps"] >= 0) & (first["latency_steps"] <= 20))
    np.testing.assert_array_equal(task.sim._latency, first["latency_steps"])
    for name in ("damping_add", "mass_scale", "kp_scale", "torque_scale", "com_offset", "friction", "solref_timeconst"):
        assert len({tuple(np.atleast_1d(row)) for row in first[name]}) == 4, f"{name} is the same on two robots"
    task.reset([1])
    for name in ("damping_add", "kp_scale", "friction"):
        assert np.all(task.deployment.drawn[name][1] != first[name][1]), name   # a new episode, a new draw
        np.testing.assert_array_equal(task.deployment.drawn[name][0], first[name][0])


def test_the_same_seed_draws_the_same_conditions_and_the_goal_task_draws_them_alike():
    draws = [SkillTask(task_config("pace", deployment="deploy"), num=3, seed=seed) for seed in (7, 7, 8)]
    for task in draws:
        task.reset()
    for name, value in draws[0].deployment.drawn.items():
        np.testing.assert_array_equal(value, draws[1].deployment.drawn[name])
    assert np.any(draws[0].deployment.drawn["kp_scale"] != draws[2].deployment.drawn["kp_scale"])
    goal = GoalTask(goal_config(deployment={"kp_scale": [0.8, 0.8], "latency_ms": [10, 10]}), num=2, seed=7)
    goal.reset()
    np.testing.assert_allclose(goal.sim.models[1].actuator_gainprm[:, 0], 0.8 * 60.0)
    np.testing.assert_array_equal(goal.sim._latency, [10, 10])


def test_configs_take_presets_files_and_mappings_and_the_policy_names_its_conditions(tmp_path):
    assert deployment_config("deploy") is DEPLOY and deployment_config(None) is NOMINAL
    path = tmp_path / "deploy.yaml"
    path.write_text("latency_ms: [0, 20]\nwhole_step_delay: true\nkp_scale: [0.9, 1.1]\n")
    config = task_config("trot", deployment=str(path))
    assert config.deployment == dataclasses.replace(NOMINAL, latency_ms=(0, 20), whole_step_delay=True,
                                                    kp_scale=(0.9, 1.1))
    meta = policy_metadata(SkillTask(task_config("trot", deployment="deploy")))
    assert meta["sim"]["deployment"] == "deploy" and meta["task_config"]["deployment"]["latency_ms"] == [0.0, 20.0]
    again = task_config("trot", **{k: v for k, v in meta["task_config"].items() if k != "name"})
    assert again.deployment == DEPLOY and preset_name(again.deployment) == "deploy"
    assert to_dict(task_config("trot"))["deployment"] == to_dict(NOMINAL)
    for bad, message in (({"latency_ms": [5, 2]}, "latency_ms"), ({"latency_ms": [0, 50]}, "latency_ms"),
                         ({"kp_scale": [float("nan"), 1]}, "kp_scale"), ({"whole_step_delay": 2}, "whole_step_delay"),
                         ({"contact_solref_s": [0.001, 0.04]}, "contact_solref_s"), ({"latency": [0, 1]}, "unknown")):
        with pytest.raises(SkillswitchError, match=message):
            task_config("trot", deployment=bad)
    with pytest.raises(SkillswitchError, match="set one"):
        task_config("trot", friction_range=(0.5, 1.0), deployment={"friction_range": [0.4, 1.0]})
    assert latency_range("0:20") == (0.0, 20.0) and latency_range("5") == (5.0, 5.0)


@pytest.mark.parametrize("options, message", [
    (["--latency-ms", "20:5"], "latency '20:5' is out of range"),
    (["--latency-ms=-1:5"], "latency '-1:5' is out of range"),   # argparse takes a bare -1:5 for an option
    (["--latency-ms", "nan:5"], "latency must be A:B"),
    (["--latency-ms", "fast"], "latency must be A:B"),
    (["--perturb", "storm"], "are neither a preset"),
    (["--perturb", "{corrupt}"], "is not valid YAML"),
    (["--perturb", "{unknown}"], "unknown DeploymentConfig key(s) 'latency'"),
    (["--perturb", "{range}"], "DeploymentConfig.torque_limit_scale = (1.2, 0.7) is out of range"),
])
def test_bad_deployment_options_are_one_line_and_a_non_zero_exit(tmp_path, capsys, options, message):
    files = {"{corrupt}": "latency_ms: [0,\n", "{unknown}": "latency: [0, 5]\n",
             "{range}": "torque_limit_scale: [1.2, 0.7]\n"}
    if options[-1] in files:
        path = tmp_path / "conditions.yaml"
        path.write_text(files[options[-1]])
        options = [*options[:-1], str(path)]
    for command in (["eval", "trot", "--policy", str(POLICIES / "trot")],
                    ["eval", "multiskill", "--policy", str(POLICIES / "multiskill")]):
        assert main([*command, *options]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("skillswitch: error: ") and message in err, err


def test_eval_under_a_latency_names_it_and_differs_from_nominal(capsys):
    base = ["eval", "pace", "--policy", str(POLICIES / "pace"), "--episodes", "2", "--json"]
    assert main(base) == 0
    nominal = json.loads(capsys.readouterr().out)
    assert "deployment" not in nominal
    assert main([*base, "--perturb", "none", "--latency-ms", "20:20"]) == 0
    late = json.loads(capsys.readouterr().out)
    assert late["deployment"] == {"latency_ms": [20.0, 20.0]} and late["perturb"] == "none"
    assert late["contact_match"] != nominal["contact_match"]


def test_robustness_json_of_a_shipped_expert_has_every_condition_with_real_values(capsys):
    assert main(["robustness", "--policy", str(POLICIES / "trot"), "--episodes", "2", "--seed", "7", "--json",
                 "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    names = [c["name"] for c in result["conditions"]]
    assert names[0] == "nominal" and names[-1] == "deploy" and "estimated_velocity" in names and len(names) == 13
    trot = result["experts"]["trot"]
    assert set(trot) == set(names) and result["composite"] is None
    assert trot["nominal"]["fall_rate"] == 0.0 and trot["nominal"]["contact_match"] > 0.8
    assert abs(trot["nominal"]["mean_forward_speed"] - 0.8) < 0.2
    assert trot["step_delay"]["contact_match"] < trot["nominal"]["contact_match"]
    everything = result["conditions"][-1]
    assert everything["estimated_velocity"] and everything["deployment"]["latency_ms"] == [0.0, 20.0]


def _recipe(tmp_path, task: dict) -> Path:
    """A tiny trot recipe in tmp_path with `task`; the shipped estimator named relative to it."""
    path = tmp_path / "trot.yaml"
    estimator = {"estimator": os.path.relpath(POLICIES / "estimator", tmp_path)} if "velocity" in task else {}
    path.write_text(json.dumps({"train": {"epoch_steps": 200, "warmup_steps": 100, "num_envs": 2,
                                          "updates_per_call": 10}, "sac": {"hidden": [16, 16]},
                                "task": {**task, **estimator}}))
    return path


TRAINED_SENSING = {"sensor_noise": "default", "velocity": "estimated"}


def test_a_recipe_trains_through_the_default_noise_on_the_estimated_velocity(tmp_path):
    from skillswitch.learn.train import SkillTrainee, run_config
    from skillswitch.tasks.layout import ESTIMATED_BLOCK
    from skillswitch.tasks.runner import run
    from skillswitch.tasks.sensors import DEFAULT_NOISE, SensedTask

    config = run_config("trot", _recipe(tmp_path, TRAINED_SENSING), steps=200)
    assert Path(config.task.estimator).resolve() == (POLICIES / "estimator").resolve()   # relative to the recipe
    task = SkillTrainee(config).task
    assert isinstance(task, SensedTask) and task.sensors == DEFAULT_NOISE and task.estimator is not None
    layout, core, seen = task.layout, task.task, []

    def observed(step) -> None:
        seen.append((step.next_obs.copy(), core.observe(step.state).copy(), task.estimate.copy()))

    run(task, lambda obs, t: np.zeros((2, 12), np.float32), 5, obs=task.reset(), on_step=observed)
    joints, velocity = layout.slice("joint_pos_minus_nominal"), layout.slice(ESTIMATED_BLOCK)
    for obs, exact, estimate in seen:
        error = obs[:, joints] - exact[:, joints]
        assert np.all(error != 0) and np.all(np.abs(error) < 6 * DEFAULT_NOISE.joint_pos_noise)
        np.testing.assert_allclose(obs[:, velocity], estimate, atol=1e-6)   # the estimator's, not the truth
        assert np.all(obs[:, velocity] != exact[:, velocity])
    with pytest.raises(SkillswitchError, match="velocity: estimated needs an estimator"):
        task_config("trot", velocity="estimated")
    with pytest.raises(SkillswitchError, match="sensor_noise"):
        task_config("trot", sensor_noise="loud")
    assert task_config("trot", velocity=True).velocity == "true"   # a recipe's bare `velocity: true`


def test_a_run_trained_under_deployment_conditions_and_sensors_records_them_and_resumes_exactly(tmp_path):
    from skillswitch.learn.train import run_config, train
    from skillswitch.npzio import load_npz

    recipe = _recipe(tmp_path, {"deployment": "deploy", **TRAINED_SENSING})
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    train(run_config("trot", recipe, steps=600), straight, progress_bar=False)
    train(run_config("trot", recipe, steps=400), resumed, progress_bar=False)
    train(run_config("trot", recipe, steps=600), resumed, resume=True, progress_bar=False)
    a, b = load_npz(straight / "policy.npz"), load_npz(resumed / "policy.npz")
    for k in a:   # the third epoch's episodes drew the same conditions and the same noise in both runs
        np.testing.assert_allclose(a[k], b[k], atol=1e-6)
    trained = json.loads((straight / "policy.json").read_text())["task_config"]
    assert trained["sensor_noise"] == "default" and trained["velocity"] == "estimated"
    assert Path(trained["estimator"]).resolve() == (POLICIES / "estimator").resolve()
    assert trained["deployment"] == to_dict(DEPLOY)


def test_the_composite_trains_and_searches_its_switches_through_the_sensors_and_records_them(tmp_path,
                                                                                          random_experts_dir):
    from skillswitch.learn.multiskill import MultiSkillTrainee, multiskill_run_config, train_multiskill
    from skillswitch.tasks.sensors import SensedTask

    recipe = tmp_path / "multiskill.yaml"
    recipe.write_text(json.dumps({
        "train": {"epoch_steps": 80, "warmup_steps": 0, "num_envs": 2, "updates_per_call": 10, "steps": 80},
        "goal": {"episode_steps": 40, "deployment": "deploy", **TRAINED_SENSING,
                 "estimator": os.path.relpath(POLICIES / "estimator", tmp_path)},
        "sac": {"hidden": [16, 16], "batch_size": 32}, "composite": {"gating_hidden": [16, 16]},
        "switch": {"population": 4, "rl_iterations_per_generation": 1, "candidate_updates": 4, "eval_episodes": 1}}))
    config = multiskill_run_config(random_experts_dir, recipe)
    assert isinstance(MultiSkillTrainee(config, tmp_path / "unused").task, SensedTask)
    train_multiskill(config, tmp_path / "run", progress_bar=False)
    meta = json.loads((tmp_path / "run" / "multiskill.json").read_text())
    assert meta["deployment"] == "deploy" and meta["goal_config"]["sensor_noise"] == "default"
    assert Path(meta["goal_config"]["estimator"]).resolve() == (POLICIES / "estimator").resolve()
    # the switch search's candidate episodes observe through the sensors as well
    from skillswitch.learn.fitness import goal_objectives
    from skillswitch.tasks.sensors import EXACT_SENSING

    sensed = goal_objectives(str(tmp_path / "run"), 1, 0, config.goal)
    exact = goal_objectives(str(tmp_path / "run"), 1, 0, dataclasses.replace(config.goal, **EXACT_SENSING))
    assert any(np.any(sensed[k] != exact[k]) for k in sensed)
