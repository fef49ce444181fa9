"""`skillswitch train` / `eval` end to end on a tiny budget: checkpoint, resume, export, errors."""
import dataclasses
import json
import shutil

import numpy as np
import pytest
import yaml

from skillswitch.cli import main
from skillswitch.config import RECIPES, recipe
from skillswitch.errors import SkillswitchError
from skillswitch.learn.train import run_config, train
from skillswitch.npzio import load_npz
from skillswitch.policies.saved import load_policy

TINY = {"train": {"epoch_steps": 400, "warmup_steps": 200, "num_envs": 2, "updates_per_call": 10},
        "sac": {"hidden": [32, 32]}}


@pytest.fixture
def tiny_config(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


def test_robots_act_on_their_own_device_with_the_actor_from_before_each_update_call(tiny_config):
    import jax

    from skillswitch.learn.loop import EpochStats, Learner
    from skillswitch.learn.train import SkillTrainee
    from skillswitch.tasks.runner import run

    trainee = SkillTrainee(run_config("trot", tiny_config, steps=800))
    learner = Learner(trainee, trainee.init_state(jax.random.PRNGKey(0)))
    learner.stats = EpochStats(trainee.component_names, trainee.train.num_envs)
    assert len(jax.devices()) == 2 and learner.acting_device == jax.devices()[1]
    calls = []

    def on_step(step):
        updates, actor = learner.updates, jax.tree.map(np.asarray, learner.state.actor_params)
        learner.learn_from(step)
        if learner.updates > updates:
            calls.append((actor, learner.policy.actor_params, learner.state.actor_params))

    run(trainee.task, learner.act, 130, obs=trainee.task.reset(), on_step=on_step, autoreset=True)
    assert len(calls) == 6   # 200 warm-up steps, then 2 updates a step in calls of 10
    for before, acting, after in calls:
        for b, a, new in zip(jax.tree.leaves(before), jax.tree.leaves(acting), jax.tree.leaves(after)):
            assert a.devices() == {jax.devices()[1]} and new.devices() == {jax.devices()[0]}
            np.testing.assert_array_equal(np.asarray(a), b)
        assert not np.array_equal(np.asarray(jax.tree.leaves(after)[0]), jax.tree.leaves(before)[0])


def test_a_warm_started_run_warms_up_on_its_own_policy_and_a_fresh_one_on_random_actions(tiny_config):
    """Warm-up steps fill the buffer before learning: uniform random actions from scratch, the
    warm-started policy's own actions (its sampled ones, as after the warm-up) with init_from."""
    import jax

    from skillswitch.learn.loop import Learner
    from skillswitch.learn.train import SkillTrainee

    def first_actions(**train):
        config = run_config("trot", tiny_config)
        config = dataclasses.replace(config, train=dataclasses.replace(config.train, **train))
        trainee = SkillTrainee(config)
        learner = Learner(trainee, trainee.init_state(jax.random.PRNGKey(0)))
        return learner.act(trainee.task.reset(), 0)

    warm = "a run"   # act() only reads whether the run was warm-started
    np.testing.assert_array_equal(first_actions(init_from=warm, warmup_steps=200),
                                  first_actions(init_from=warm, warmup_steps=0))
    fresh, learning = first_actions(warmup_steps=200), first_actions(warmup_steps=0)
    assert np.abs(fresh - learning).max() > 0.1 and np.abs(fresh).max() > 0.5   # uniform in [-1, 1]


def test_train_exports_a_loadable_policy_and_eval_reads_it(tmp_path, tiny_config, capsys):
    run = tmp_path / "run"
    summary = train(run_config("trot", tiny_config, steps=800), run, progress_bar=False)
    assert summary["train/updates"] == 600  # (800 - 200) env steps at 1 update per step
    assert (run / "config.yaml").is_file() and list((run / "tb").glob("events.out.tfevents.*"))
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["task"]["name"] == "trot" and saved["sac"]["gamma"] == 0.955 and saved["train"]["steps"] == 800
    policy = load_policy(run)
    assert policy.skill == "trot" and policy.metadata["obs_dim"] == 23 and policy.metadata["epoch"] == 2
    assert policy.act(np.zeros((3, 23), np.float32)).shape == (3, 12)
    assert main(["eval", "trot", "--policy", str(run), "--episodes", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["skill"] == "trot" and result["episodes"] == 2
    assert set(result) >= {"fall_rate", "mean_forward_speed", "speed_target", "contact_match", "gait",
                           "mean_episode_return", "cost_of_transport"}


def test_resume_continues_exactly_and_survives_a_torn_checkpoint(tmp_path, tiny_config):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    train(run_config("trot", tiny_config, steps=1200), straight, progress_bar=False)
    train(run_config("trot", tiny_config, steps=800), resumed, progress_bar=False)
    # a crash while writing the next checkpoint leaves a partial folder that `latest` does not name
    torn = resumed / "checkpoint" / "epoch-00003"
    torn.mkdir()
    (torn / "learner.npz").write_bytes(b"half a file")
    train(run_config("trot", tiny_config, steps=1200), resumed, resume=True, progress_bar=False)
    a, b = load_npz(straight / "policy.npz"), load_npz(resumed / "policy.npz")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], atol=1e-6)
    assert (resumed / "checkpoint" / "latest").read_text() == "epoch-00003"
    rows = [json.loads(line) for line in (resumed / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in rows] == [400, 800, 1200]
    assert rows[-1]["wall_s"] > rows[1]["wall_s"]


def test_several_skills_train_at_once_each_into_its_own_run_and_resume_exactly(tmp_path, capsys):
    configs = tmp_path / "configs"
    configs.mkdir()
    for skill in ("trot", "recovery"):
        (configs / f"{skill}.yaml").write_text(yaml.safe_dump(
            {**TINY, "train": {**TINY["train"], "epoch_steps": 200, "warmup_steps": 100}}))
    together, resumed = tmp_path / "together", tmp_path / "resumed"
    assert main(["train", "trot", "recovery", "--config-dir", str(configs), "--out", str(together), "--steps", "400",
                 "--quiet"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["out"] == str(together) and printed["runs"]["trot"]["train/updates"] == 270  # from the 128th step (one batch) on
    # interrupted with only the trot's first epoch done: --resume continues it and starts the recovery
    assert main(["train", "trot", "--config", str(configs / "trot.yaml"), "--out", str(resumed / "trot"),
                 "--steps", "200", "--quiet"]) == 0
    assert main(["train", "trot", "recovery", "--out", str(resumed), "--steps", "200", "--config-dir", str(configs),
                 "--quiet"]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main(["train", "trot", "recovery", "--config-dir", str(configs), "--out", str(resumed), "--steps", "400",
                 "--resume", "--quiet"]) == 0
    for skill in ("trot", "recovery"):
        a, b = load_npz(together / skill / "policy.npz"), load_npz(resumed / skill / "policy.npz")
        for k in a:
            np.testing.assert_allclose(a[k], b[k], atol=1e-6)
        rows = [json.loads(line) for line in (resumed / skill / "metrics.jsonl").read_text().splitlines()]
        assert [r["env_steps"] for r in rows] == [200, 400]
        assert yaml.safe_load((together / skill / "config.yaml").read_text())["skill"] == skill
    # and each run is the one `train SKILL` makes alone
    train(run_config("recovery", configs / "recovery.yaml", steps=400), tmp_path / "alone", progress_bar=False)
    np.testing.assert_array_equal(load_npz(tmp_path / "alone" / "policy.npz")["w0"],
                                  load_npz(together / "recovery" / "policy.npz")["w0"])
    assert main(["train", "trot", "pace", "--config", str(configs / "trot.yaml")]) == 2
    assert "--config-dir" in capsys.readouterr().err


def test_recovery_uses_its_own_discount():
    assert run_config("recovery").sac.gamma == 0.995 and run_config("gallop").sac.gamma == 0.955


def test_bad_runs_and_configs_are_one_line_errors(tmp_path, tiny_config):
    with pytest.raises(SkillswitchError, match="unknown skill 'walk'"):
        run_config("walk")
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"train": {"epochs": 3}}))
    with pytest.raises(SkillswitchError, match="unknown TrainConfig key"):
        run_config("trot", bad)
    bad.write_text(yaml.safe_dump({"sac": {"lr": -1}}))
    with pytest.raises(SkillswitchError, match="lr"):
        run_config("trot", bad)
    bad.write_text("train: [unclosed")
    with pytest.raises(SkillswitchError, match="not valid YAML"):
        run_config("trot", bad)
    with pytest.raises(SkillswitchError, match="does not exist"):
        run_config("trot", tmp_path / "missing.yaml")
    with pytest.raises(SkillswitchError, match="nothing to resume"):
        train(run_config("trot", tiny_config, steps=400), tmp_path / "empty", resume=True, progress_bar=False)


def test_eval_rejects_missing_corrupt_and_foreign_policies(tmp_path, tiny_config, capsys):
    run = tmp_path / "run"
    train(run_config("bound", tiny_config, steps=400), run, progress_bar=False)
    assert main(["eval", "trot", "--policy", str(run)]) == 2
    assert "trained for 'bound', not 'trot'" in capsys.readouterr().err
    assert main(["eval", "bound", "--policy", str(tmp_path / "nope")]) == 2
    assert "policy not found" in capsys.readouterr().err
    broken = tmp_path / "broken"
    shutil.copytree(run, broken)
    (broken / "policy.npz").write_bytes(b"not an archive")
    assert main(["eval", "bound", "--policy", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "corrupt or unreadable .npz" in err and err.count("\n") == 1
    (broken / "policy.json").write_text("{")
    assert main(["eval", "bound", "--policy", str(broken)]) == 2
    assert "corrupt policy metadata" in capsys.readouterr().err


@pytest.mark.parametrize("skill", ["recovery", "trot", "pace", "bound", "gallop"])
def test_shipped_configs_load(skill):
    path = recipe(skill)
    config = run_config(skill, path)
    assert config.task.name == skill and config.train.epoch_steps == 5000


def test_ship_writes_a_self_describing_folder(tmp_path, tiny_config):
    import os
    import subprocess
    import sys

    run = tmp_path / "run"
    train(run_config("pace", tiny_config, steps=400), run, progress_bar=False)
    out = tmp_path / "shipped"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    done = subprocess.run([sys.executable, "-m", "skillswitch.cli", "ship", "pace", "--run", str(run),
                           "--out", str(out), "--episodes", "2", "--video-seconds", "1"], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    for name in ("policy.npz", "policy.json", "config.yaml", "eval.json", "robustness.json", "learning_curve.png",
                 "footfalls.png", "video.mp4"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "eval.json").read_text())["skill"] == "pace"
    robustness = json.loads((out / "robustness.json").read_text())
    assert robustness["push_50n"]["push_n"] == 50.0 and robustness["friction_0.5"]["friction"] == 0.5
    assert load_policy(out).skill == "pace"
    # shipped again with a video length of 0: no episode media, and none left from the first
    from skillswitch.ship import ship_policy

    again = ship_policy("pace", run, out, episodes=2, force=True, video_s=0.0)
    assert again == {**json.loads((out / "eval.json").read_text()), "policy": str(out)}
    assert not (out / "footfalls.png").exists() and not (out / "video.mp4").exists()
    assert (out / "learning_curve.png").stat().st_size > 0


def test_speed_curriculum_follows_the_robot_and_resumes_exactly(tmp_path):
    path = tmp_path / "curriculum.yaml"
    path.write_text(yaml.safe_dump({**TINY, "task": {"speed_curriculum_lead": 0.3, "speed_curriculum_start": 0.2}}))
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    train(run_config("pace", path, steps=1600), straight, progress_bar=False)
    train(run_config("pace", path, steps=800), resumed, progress_bar=False)
    train(run_config("pace", path, steps=1600), resumed, resume=True, progress_bar=False)
    rows = [json.loads(line) for line in (straight / "metrics.jsonl").read_text().splitlines()]
    targets = [r["task/target_speed"] for r in rows]
    assert targets[0] == 0.2 and all(b >= a for a, b in zip(targets, targets[1:])) and max(targets) <= 0.8
    for a, b in zip(rows[1:], rows):  # each epoch's target: the previous one's speed + lead, never lower
        assert a["task/target_speed"] == pytest.approx(min(0.8, max(b["task/target_speed"], b["gait/forward_speed"] + 0.3)))
    again = [json.loads(line) for line in (resumed / "metrics.jsonl").read_text().splitlines()]
    assert [r["task/target_speed"] for r in again] == pytest.approx(targets)


def test_init_from_starts_a_turning_gait_from_a_straight_one(tmp_path, tiny_config):
    """A run with one more (trailing) input starts from a trained run's networks, unchanged on the old inputs."""
    import jax

    from skillswitch.learn import sac, sac_io
    from skillswitch.learn.run_checkpoints import learner_path
    from skillswitch.learn.sac_networks import twin_critic

    straight = tmp_path / "straight"
    train(run_config("trot", tiny_config, steps=400), straight, progress_bar=False)
    source = sac_io.load_learner(learner_path(straight))
    config = run_config("trot", tiny_config)
    template = sac.init(jax.random.PRNGKey(5), source.obs_dim + 1, source.act_dim, config.sac)
    widened = sac_io.warm_start(template, source)
    obs = np.random.default_rng(0).normal(size=(6, source.obs_dim)).astype(np.float32)
    command = np.random.default_rng(1).uniform(-1, 1, size=(6, 1)).astype(np.float32)
    np.testing.assert_allclose(sac.act(widened, np.hstack([obs, command]), None, deterministic=True),
                               sac.act(source, obs, None, deterministic=True), atol=1e-6)
    action = np.zeros((6, source.act_dim), np.float32)
    q_old = twin_critic(source.config).apply(source.critic_params, obs, action)
    q_new = twin_critic(template.config).apply(widened.critic_params, np.hstack([obs, command]), action)
    np.testing.assert_allclose(q_new, q_old, atol=1e-5)
    assert float(widened.log_alpha) == float(source.log_alpha)
    # through the CLI config: the turning run starts from the straight run and trains on
    path = tmp_path / "turning.yaml"
    path.write_text(yaml.safe_dump({**TINY, "train": {**TINY["train"], "init_from": str(straight), "warmup_steps": 0},
                                    "task": {"yaw_rate_command_range": [-1.0, 1.0]}}))
    turning = tmp_path / "turning"
    train(run_config("trot", path, steps=400), turning, progress_bar=False)
    assert load_policy(turning).metadata["obs_dim"] == source.obs_dim + 1
    with pytest.raises(SkillswitchError, match="init_from .* is not a run directory"):
        learner_path(tmp_path / "nowhere")
    bigger = sac.init(jax.random.PRNGKey(5), source.obs_dim, source.act_dim, sac.SACConfig.from_dict({"hidden": [16]}))
    with pytest.raises(SkillswitchError, match="only trailing observation entries may be added"):
        sac_io.warm_start(bigger, source)


def test_init_from_a_run_config_trains_the_first_stage_then_this_one_and_resumes_either(tmp_path, tiny_config):
    """One command retrains a staged recipe: the first stage runs into OUT/init-run, the second
    starts from it; an interrupted first stage continues with --resume, a finished one is kept."""
    from skillswitch.learn import sac_io
    from skillswitch.learn.run_checkpoints import learner_path
    from skillswitch.learn.train import INIT_RUN

    stage1 = tmp_path / "stage1.yaml"
    stage1.write_text(yaml.safe_dump({**TINY, "train": {**TINY["train"], "steps": 800}}))
    stage2 = tmp_path / "stage2.yaml"
    stage2.write_text(yaml.safe_dump({**TINY, "train": {**TINY["train"], "init_from": str(stage1), "warmup_steps": 0,
                                                        "steps": 400},
                                      "task": {"yaw_rate_command_range": [-1.0, 1.0]}}))
    # the first stage is interrupted after one epoch (as if the session ended)
    train(run_config("trot", stage1, steps=400), tmp_path / "run" / INIT_RUN, progress_bar=False)
    with pytest.raises(SkillswitchError, match="already holds a first stage; pass --resume"):
        train(run_config("trot", stage2), tmp_path / "run", progress_bar=False)
    summary = train(run_config("trot", stage2), tmp_path / "run", resume=True, progress_bar=False)
    first = json.loads((tmp_path / "run" / INIT_RUN / "metrics.jsonl").read_text().splitlines()[-1])
    assert first["env_steps"] == 800 and summary["train/updates"] > 0
    assert load_policy(tmp_path / "run").metadata["obs_dim"] == 24
    assert yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["train"]["init_from"] == str(stage1)
    # the same from scratch in one call gives the same policy
    train(run_config("trot", stage2), tmp_path / "fresh", progress_bar=False)
    a, b = load_npz(tmp_path / "run" / "policy.npz"), load_npz(tmp_path / "fresh" / "policy.npz")
    for k in a:
        np.testing.assert_allclose(a[k], b[k], atol=1e-6)
    # extending the second stage leaves the finished first stage alone
    before = learner_path(tmp_path / "fresh" / INIT_RUN).stat().st_mtime_ns
    train(run_config("trot", stage2, steps=800), tmp_path / "fresh", resume=True, progress_bar=False)
    assert learner_path(tmp_path / "fresh" / INIT_RUN).stat().st_mtime_ns == before
    assert sac_io.load_learner(learner_path(tmp_path / "fresh")).obs_dim == 24


def updates(train) -> float:
    """SAC updates a run config's train section owes: updates_per_step for each step after the warm-up."""
    return (train.steps - train.warmup_steps) * train.updates_per_step


def test_a_config_extends_its_base_and_states_only_what_it_changes(tmp_path):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump({**TINY, "task": {"velocity_alpha": -8.0,
                                                                        "weights": {"velocity": 0.3}}}))
    (tmp_path / "child.yaml").write_text("extends: base.yaml\ntrain:\n  steps: 1200\ntask:\n  weights:\n"
                                         "    yaw_rate: 0.2\n")
    child, base = run_config("trot", tmp_path / "child.yaml"), run_config("trot", tmp_path / "base.yaml")
    assert child.train.steps == 1200 and child.train.epoch_steps == 400 and child.sac.hidden == (32, 32)
    assert child.task.velocity_alpha == -8.0
    assert child.task.weights == {**base.task.weights, "yaw_rate": 0.2}   # merged term by term
    (tmp_path / "base.yaml").write_text("extends: child.yaml\n")
    with pytest.raises(SkillswitchError, match="makes a cycle"):
        run_config("trot", tmp_path / "child.yaml")
    (tmp_path / "child.yaml").write_text("extends: gone.yaml\n")
    with pytest.raises(SkillswitchError, match="gone.yaml' does not exist \\(extended by"):
        run_config("trot", tmp_path / "child.yaml")
    # the shipped second stage is its first stage with what the header says changed
    configs = RECIPES
    stage1, stage2 = run_config("gallop", configs / "gallop-stage1.yaml"), run_config("gallop", configs / "gallop.yaml")
    assert stage2.sac == stage1.sac and stage2.train.num_envs == stage1.train.num_envs
    assert stage2.task.yaw_rate_command_range == stage1.task.yaw_rate_command_range == (-1.0, 1.0)
    assert (stage1.task.weights["velocity"], stage2.task.weights["velocity"]) == (0.4, 0.8)
    assert (stage1.task.weights["yaw_rate"], stage2.task.weights["yaw_rate"]) == (0.15, 0.6)
    assert stage1.task.gait_duty == stage2.task.gait_duty == 0.35   # the stance the gallop holds at speed
    assert stage1.task.observe_desired_contact and stage2.task.observe_desired_contact   # and the bound's, below
    assert not run_config("pace", configs / "pace.yaml").task.observe_desired_contact
    # the gallop's stage 2 runs 1.5e5 env steps (its speed is budget-bound at 1e5), and its updates
    # stay under the pace's
    assert stage1.train.steps + stage2.train.steps <= 250_000
    assert updates(stage1.train) + updates(stage2.train) < updates(run_config("pace", configs / "pace.yaml").train)
    # pattern and speed, then the turn; the bound's stage 2 also weights speed 0.6 (from 0.4) for 1.5e5
    # steps, and the bound observes its pattern at 0.5 updates per env step
    for skill, speed_weights, steps, updates_per_step, observes_pattern in (
            ("bound", (0.4, 0.6), 250_000, 0.5, True), ("trot", (0.17, 0.17), 200_000, 0.3, False)):
        stage1, stage2 = run_config(skill, configs / f"{skill}-stage1.yaml"), run_config(skill, configs / f"{skill}.yaml")
        assert stage2.sac == stage1.sac and stage2.task.gait == stage1.task.gait == skill
        assert (stage1.task.weights["yaw_rate"], stage2.task.weights["yaw_rate"]) == (0.15, 0.4)
        assert (stage1.task.weights["velocity"], stage2.task.weights["velocity"]) == speed_weights
        assert {k: v for k, v in stage2.task.weights.items() if k not in ("yaw_rate", "velocity")} == \
            {k: v for k, v in stage1.task.weights.items() if k not in ("yaw_rate", "velocity")}
        assert stage2.train.init_from.endswith(f"{skill}-stage1.yaml") and stage2.train.warmup_steps == 0
        assert stage1.train.steps + stage2.train.steps == steps
        assert stage1.train.updates_per_step == stage2.train.updates_per_step == updates_per_step
        assert stage1.task.observe_desired_contact == stage2.task.observe_desired_contact == observes_pattern
    # the speed-commanded trot: the trot's second stage with a speed command and a wider turn command
    stage2, commanded = run_config("trot", configs / "trot.yaml"), run_config("trot", configs / "trot-command.yaml")
    assert commanded.task.speed_command_range == (0.0, 0.8) and commanded.task.yaw_rate_command_range == (-2.0, 2.0)
    assert commanded.train == stage2.train and commanded.sac == stage2.sac   # from trot-stage1.yaml, 1e5 steps
    # and speed tracking weighted twice the trot's, which held its pattern at 0.8 of the commanded speed
    assert commanded.task.weights["velocity"] == 0.34
    assert dataclasses.replace(commanded.task, speed_command_range=None, yaw_rate_command_range=(-1.0, 1.0),
                               weights={**commanded.task.weights, "velocity": 0.17}) == stage2.task
    # the pace: against chatter both the action rate and the action's second difference, and no other
    # expert pays the second difference
    pace = run_config("pace", configs / "pace.yaml").task
    assert (pace.weights["action_rate"], pace.weights["action_acceleration"], pace.observe_previous_action) == (0.2, 0.01, True)
    for name in ("recovery", "trot-command", "bound", "gallop"):
        assert run_config(name.split("-")[0], configs / f"{name}.yaml").task.weights["action_acceleration"] == 0.0


def test_both_trainees_are_what_the_training_loop_takes(random_experts_dir, tmp_path):
    from skillswitch.learn.multiskill import MultiSkillTrainee, multiskill_run_config
    from skillswitch.learn.loop import Trainee
    from skillswitch.learn.train import SkillTrainee

    assert isinstance(SkillTrainee(run_config("trot")), Trainee)
    multi = MultiSkillTrainee(multiskill_run_config(random_experts_dir), tmp_path / "run")
    try:
        assert isinstance(multi, Trainee)
    finally:
        multi.close()
    assert not isinstance(object(), Trainee)
