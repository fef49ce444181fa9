"""Bad input gets one clear line and a non-zero exit; nothing half-written; the envs and saved
policies fit gymnasium.  Each case here was a traceback, a silent wrong number or a lost run once."""
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import yaml

import skillswitch
from skillswitch import jsonio, runtime
from skillswitch.cli import main
from skillswitch.config import load_yaml
from skillswitch.errors import SkillswitchError
from skillswitch.learn.train import INIT_RUN, run_config
from skillswitch.policies.multiskill import load_multiskill
from skillswitch.policies.saved import load_policy
from skillswitch.tasks import goal_config, task_config

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "policies"
TINY = {"train": {"epoch_steps": 200, "warmup_steps": 100, "num_envs": 2, "updates_per_call": 10},
        "sac": {"hidden": [32, 32]}}


def one_line_error(capsys, argv) -> str:
    """Run the CLI; assert it failed with exit status 2 and one line on stderr; return that line."""
    try:
        code = main(argv)
    except SystemExit as exit_:   # argparse's usage errors
        code = exit_.code
    captured = capsys.readouterr()
    assert code == 2, captured
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err, captured.err
    return captured.err


def edited_policy(tmp_path, name, edit) -> str:
    """A copy of the shipped trot expert whose policy.npz arrays went through `edit`."""
    folder = tmp_path / name
    shutil.copytree(POLICIES / "trot", folder)
    arrays = dict(np.load(folder / "policy.npz"))
    edit(arrays)
    np.savez(folder / "policy.npz", **arrays)
    return str(folder)


# ---------------------------------------------------------------- the command line
@pytest.mark.parametrize("argv, says", [
    (["eval", "trot", "--policy", "policies/trot", "--seed", "-1"], "--seed: must be an integer >= 0"),
    (["eval", "multiskill", "--policy", "policies/multiskill", "--seed", "-1"], "--seed: must be an integer >= 0"),
    (["eval", "trot", "--policy", "policies/trot", "--push", "inf"], "--push: must be a number in [0, 1000], got inf"),
    (["eval", "trot", "--policy", "policies/trot", "--friction", "nan"], "--friction"),
    (["eval", "trot", "--policy", "policies/trot", "--push", "5000"], "--push: must be a number in [0, 1000]"),
    (["eval", "trot", "--policy", "policies/trot", "--yaw-rate", "3"], "outside the turn commands"),
    (["eval", "trot", "--policy", "policies/trot", "--episodes", "0"], "--episodes: must be an integer >= 1"),
    (["eval", "trot", "--policy", "policies/trot", "--x1", "1"], "eval trot: error: unrecognized arguments: --x1 1"),
    (["eval", "multiskill", "--policy", "policies/multiskill", "--yaw-rate", "1"],
     "eval multiskill: error: unrecognized arguments: --yaw-rate 1"),
    (["eval", "estimator", "--policy", "policies/estimator", "--push", "5"], "unrecognized arguments: --push 5"),
    (["eval", "multiskill", "--policy", "policies/multiskill", "--x2", "100"], "beyond the farthest goal"),
    (["eval", "multiskill", "--policy", "policies/multiskill", "--episode-s", "0"], "--episode-s: must be a finite number >= 0.04"),
    (["eval", "trot", "--policy", "policies/trot", "--speed", "0.5"], "trained without a speed command"),
    (["eval", "walk", "--policy", "policies/trot"], "argument POLICY: invalid choice: 'walk'"),
    (["ship", "walk", "--run", "runs/x"], "argument KIND: invalid choice: 'walk'"),
    (["eval", "trot", "--policy", "policies/trot", "--estimator", "policies/estimator"],
     "--estimator applies with --velocity estimated only"),
    (["train", "trot", "--steps", "0"], "--steps: must be integer >= 1"),
])
def test_bad_options_are_one_line_errors(capsys, monkeypatch, argv, says):
    monkeypatch.chdir(ROOT)
    assert says in one_line_error(capsys, argv)


@pytest.mark.parametrize("edit, says", [
    (lambda a: a.update({k: np.full_like(v, np.nan) for k, v in a.items() if v.ndim}), "NaN or infinite"),
    (lambda a: a.update(b0=np.array(["x"] * 256)), "not floating point"),
    (lambda a: a.update(w3=a["w2"], b3=a["b2"], w2=np.eye(256, dtype=np.float32), b2=np.zeros(256, np.float32)),
     "hidden layers [256, 256, 256], its metadata records [256, 256]"),
    (lambda a: a.update(extra=np.zeros(3, np.float32)), "unexpected extra"),
    (lambda a: a.pop("log_std_max"), "missing log_std_max"),
])
def test_broken_policy_weights_are_refused_where_they_load(tmp_path, capsys, edit, says):
    assert says in one_line_error(capsys, ["eval", "trot", "--policy", edited_policy(tmp_path, "p", edit)])


@pytest.mark.parametrize("field, value", [("obs_dim", "24"), ("obs_dim", 23), ("act_dim", 11), ("skill", "walk"),
                                          ("observation_layout", [["gravity_base", "3"]])])
def test_policy_metadata_of_the_wrong_type_is_refused(tmp_path, capsys, field, value):
    folder = tmp_path / "p"
    shutil.copytree(POLICIES / "trot", folder)
    meta = json.loads((folder / "policy.json").read_text())
    (folder / "policy.json").write_text(json.dumps({**meta, field: value}))
    err = one_line_error(capsys, ["eval", "trot", "--policy", str(folder)])
    assert "policy metadata" in err and ("obs_dim" in err or field in err)


def test_json_output_is_strict(capsys, monkeypatch):
    from skillswitch.evaluate import rollout

    monkeypatch.setattr(rollout, "evaluate", lambda *a, **k: {"cost_of_transport": math.nan, "x": [math.inf, 1.0],
                                                              "n": np.float32(2.5)})
    assert main(["eval", "trot", "--policy", str(POLICIES / "trot"), "--json"]) == 0
    out = capsys.readouterr().out
    assert json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}")) == {
        "cost_of_transport": None, "x": [None, 1.0], "n": 2.5, "policy": str(POLICIES / "trot")}
    assert jsonio.dumps({"a": float("-inf")}) == '{"a": null}'


def test_non_finite_actions_and_settings_are_refused_where_they_enter():
    env = skillswitch.make("trot")
    env.reset(seed=0)
    action = np.zeros(12, np.float32)
    action[3] = np.nan
    with pytest.raises(SkillswitchError, match=r"robot\(s\) \[0\] got NaN"):
        env.step(action)
    with pytest.raises(SkillswitchError, match="shape"):
        env.step(np.zeros(11))
    goal = skillswitch.make("goal")
    goal.reset(seed=0)
    with pytest.raises(SkillswitchError, match="finite"):
        goal.step(np.full(12, np.inf))
    for bad in ({"push_force": math.inf}, {"friction": math.nan}, {"gait_period": "0.4"}):
        with pytest.raises(SkillswitchError, match="out of range"):
            task_config("trot", **bad)
    with pytest.raises(SkillswitchError, match="out of range"):
        goal_config(gallop_heading_deg="90")   # was a TypeError from its comparison
    with pytest.raises(SkillswitchError, match="beyond the farthest goal"):
        goal_config(x2=15.5)


def test_an_unstable_simulation_raises_instead_of_resetting_silently():
    from skillswitch.tasks.goal import GoalTask

    task = GoalTask(goal_config(), num=2, seed=0)
    task.reset()
    task.sim.push(1, [1e9, 0.0, 0.0], 0.2)   # far beyond any config's bound: MuJoCo would reset robot 1
    with pytest.raises(SkillswitchError, match="simulation of robot 1 went unstable"):
        for _ in range(5):
            task.step(np.zeros((2, 12)))


# ---------------------------------------------------------------- configs and runs
def test_yaml_reads_exponents_as_numbers_and_keeps_error_positions(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("train:\n  steps: 1e4\nsac:\n  lr: 3e-4\n  init_alpha: .5\n")
    config = run_config("trot", path)
    assert config.sac.lr == 3e-4 and config.sac.init_alpha == 0.5
    assert config.train.steps == 10_000 and isinstance(config.train.steps, int)
    path.write_text("train:\n  steps: 100\n  seed: [1, 2\n")
    with pytest.raises(SkillswitchError, match=r"not valid YAML at line 4, column 1: expected ',' or ']'"):
        load_yaml(path)


def write_tiny(path: Path, **train_values) -> Path:
    path.write_text(yaml.safe_dump({**TINY, "train": {**TINY["train"], **train_values}}))
    return path


def test_steps_and_seed_reach_every_stage_of_a_staged_recipe(tmp_path):
    stage1 = write_tiny(tmp_path / "stage1.yaml", steps=100_000)
    stage2 = write_tiny(tmp_path / "stage2.yaml", init_from=str(stage1), warmup_steps=0, steps=100_000)
    code = main(["train", "trot", "--config", str(stage2), "--steps", "200", "--seed", "3", "--out",
                 str(tmp_path / "run"), "--quiet"])
    assert code == 0
    for run in (tmp_path / "run" / INIT_RUN, tmp_path / "run"):
        saved = yaml.safe_load((run / "config.yaml").read_text())
        assert saved["train"]["steps"] == 200 and saved["train"]["seed"] == 3
        assert json.loads((run / "checkpoint" / "epoch-00001" / "progress.json").read_text())["env_steps"] == 200


def test_resume_reuses_the_saved_config_keeps_two_checkpoints_and_a_failed_resume_writes_nothing(tmp_path, capsys):
    run = tmp_path / "run"
    config = write_tiny(tmp_path / "tiny.yaml")
    assert main(["train", "trot", "--config", str(config), "--steps", "400", "--out", str(run), "--quiet"]) == 0
    # no --config: the run's own config.yaml, extended by --steps (it used to say the settings differ)
    assert main(["train", "trot", "--steps", "600", "--out", str(run), "--resume", "--quiet"]) == 0
    checkpoints = run / "checkpoint"
    assert sorted(p.name for p in checkpoints.glob("epoch-*")) == ["epoch-00002", "epoch-00003"]
    # an unreadable newest checkpoint: resume from the one before, and say so
    (checkpoints / "epoch-00003" / "learner.npz").write_bytes(b"torn")
    capsys.readouterr()
    assert main(["train", "trot", "--steps", "800", "--out", str(run), "--resume", "--quiet"]) == 0
    assert "resuming from epoch-00002 instead" in capsys.readouterr().err
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in rows] == [200, 400, 600, 800]
    # both kept checkpoints unreadable: one line, and config.yaml, metrics and logs as they were
    for folder in checkpoints.glob("epoch-*"):
        (folder / "learner.npz").write_bytes(b"torn")
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    assert "no readable checkpoint" in one_line_error(
        capsys, ["train", "trot", "--steps", "1000", "--out", str(run), "--resume", "--quiet"])
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before


# ---------------------------------------------------------------- shipped files
def shipped_copy(tmp_path) -> Path:
    """The shipped experts and composite, without their figures and videos."""
    root = tmp_path / "policies"
    for folder in POLICIES.iterdir():
        (root / folder.name).mkdir(parents=True)
        for name in ("policy.npz", "policy.json", "config.yaml", "gating.npz", "multiskill.json"):
            if (folder / name).is_file():
                shutil.copyfile(folder / name, root / folder.name / name)
    return root


def test_ship_does_not_replace_an_expert_a_composite_depends_on(tmp_path, capsys):
    from skillswitch.ship import ship_policy

    shipped = shipped_copy(tmp_path)
    other = Path(edited_policy(tmp_path, "retrained", lambda a: a.update(b0=a["b0"] + 0.01)))
    before = (shipped / "trot" / "policy.npz").read_bytes()
    err = one_line_error(capsys, ["ship", "trot", "--run", str(other), "--out", str(shipped / "trot")])
    assert "already holds another policy" in err and "multiskill depends on it" in err and "--force" in err
    assert (shipped / "trot" / "policy.npz").read_bytes() == before
    load_multiskill(shipped / "multiskill")   # still loads
    # the same policy again is no replacement
    ship_policy("trot", shipped / "trot", shipped / "trot", episodes=1, video_s=0.2)


@pytest.mark.parametrize("edit", ["policy.json", "policy.npz"])
def test_composite_hashes_cover_every_file_that_changes_an_expert(tmp_path, edit):
    shipped = shipped_copy(tmp_path)
    if edit == "policy.json":   # a different clock would change what the composite does, with the same weights
        meta = json.loads((shipped / "bound" / "policy.json").read_text())
        meta["gait"]["period_s"] = 0.5
        (shipped / "bound" / "policy.json").write_text(json.dumps(meta))
    else:
        arrays = dict(np.load(shipped / "bound" / "policy.npz"))
        arrays["b0"] = arrays["b0"] + 1e-3
        np.savez(shipped / "bound" / "policy.npz", **arrays)
    with pytest.raises(SkillswitchError, match=f"expert 'bound' .* has changed .*{edit}"):
        load_multiskill(shipped / "multiskill")


# ---------------------------------------------------------------- standard tools
def test_gymnasium_ids_are_registered_and_make_takes_a_policy():
    for task, env_id in skillswitch.ENV_IDS.items():
        assert env_id in gymnasium.registry
    for skill in ("recovery", "trot", "pace", "bound", "gallop"):
        policy = load_policy(POLICIES / skill)
        env = gymnasium.make(skillswitch.ENV_IDS[skill], policy=POLICIES / skill)
        obs, _ = env.reset(seed=0)
        assert obs.shape == (policy.metadata["obs_dim"],)
        obs, reward, *_ = env.step(policy.act(obs[None])[0])
        assert np.isfinite(reward)
    composite = load_multiskill(POLICIES / "multiskill")
    env = skillswitch.make("goal", policy=POLICIES / "multiskill")
    obs, _ = env.reset(seed=0)
    obs, reward, _, _, info = env.step(composite.act(obs[None])[0])
    assert np.isfinite(reward) and set(info) == {"components", "distance"}
    # a folder of experts gives the goal task they are composed in
    assert skillswitch.make("goal", policy=POLICIES).observation_space.shape[0] == obs.shape[0] - 2  # no thresholds
    with pytest.raises(SkillswitchError, match="trained for 'trot', not 'pace'"):
        skillswitch.make("pace", policy=POLICIES / "trot")


def test_vector_env_offers_next_step_autoreset_for_gymnasium_wrappers():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    with pytest.raises(ValueError, match="NEXT_STEP"):   # what gymnasium says of a same-step env
        NormalizeObservation(skillswitch.make_vec("bound", num_envs=2))
    vec = gymnasium.make_vec("skillswitch/Bound-v0", num_envs=3, vectorization_mode="vector_entry_point",
                             autoreset_mode="next_step", episode_steps=3)
    vec = RecordEpisodeStatistics(NormalizeObservation(vec))
    vec.reset(seed=1)
    ended = []
    for t in range(5):
        _, reward, terminated, truncated, info = vec.step(np.zeros((3, 12), np.float32))
        ended.append(bool((terminated | truncated).all()))
        if t == 3:   # the step after the episodes ended starts new ones
            assert np.all(reward == 0.0) and not (terminated | truncated).any()
    assert ended == [False, False, True, False, False]


def test_make_and_make_vec_take_the_same_tasks():
    for task in skillswitch.ENV_IDS:
        env, vec = skillswitch.make(task), skillswitch.make_vec(task, num_envs=2)
        assert vec.single_observation_space == env.observation_space
    vec = skillswitch.make_vec("goal", num_envs=2, episode_steps=2)
    vec.reset(seed=0)
    for _ in range(2):
        obs, reward, terminated, truncated, infos = vec.step(np.zeros((2, 12)))
    assert truncated.all() and "final_obs" in infos and infos["components"]["r_g"].shape == (2,)
    with pytest.raises(SkillswitchError, match=r"^unknown task 'walk'; valid tasks: recovery, trot, pace, bound, "
                                               r"gallop, goal$"):
        skillswitch.make_vec("walk", num_envs=2)


def test_render_modes_are_validated(monkeypatch):
    with pytest.raises(SkillswitchError, match="unknown render_mode 'rgb'"):
        skillswitch.make("trot", render_mode="rgb")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(SkillswitchError, match="needs a display"):
        skillswitch.make("trot", render_mode="human")


PROCESS_SETTINGS = ("OPENBLAS_NUM_THREADS", "XLA_FLAGS", "MUJOCO_GL", "JAX_COMPILATION_CACHE_DIR")


def test_importing_skillswitch_changes_nothing_in_the_process():
    environment = {k: v for k, v in os.environ.items() if k not in (*PROCESS_SETTINGS, "DISPLAY", "WAYLAND_DISPLAY")}
    code = ("import os, sys, skillswitch, skillswitch.cli; "
            f"print([k for k in {PROCESS_SETTINGS!r} if k in os.environ], "
            "[m for m in ('numpy', 'mujoco', 'jax') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["[]", "[]"]


def test_the_entry_points_settings_give_the_trainer_its_acting_device():
    environment = {k: v for k, v in os.environ.items() if k not in PROCESS_SETTINGS}
    code = ("from skillswitch import runtime; runtime.configure(); import os, jax; "
            "print(len(jax.devices()), os.environ['OPENBLAS_NUM_THREADS'])")
    out = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(runtime.XLA_HOST_DEVICES), "1"]
    import jax

    assert len(jax.devices()) == runtime.XLA_HOST_DEVICES   # this process: tests/conftest.py configured it


def test_a_remote_worker_gets_the_settings_but_not_this_machines_folders():
    environment = {k: v for k, v in os.environ.items() if k not in PROCESS_SETTINGS}
    code = "import json; from skillswitch import runtime; print(json.dumps(runtime.worker_environment()))"
    out = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == {"OPENBLAS_NUM_THREADS": "1", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                                      "XLA_FLAGS": f"--xla_force_host_platform_device_count={runtime.XLA_HOST_DEVICES} "
                                                   "--xla_backend_optimization_level=1"}


def test_rendering_finds_a_headless_backend_with_the_entry_points_settings():
    environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    code = ("from skillswitch import runtime; runtime.configure(); import skillswitch; "
            "env = skillswitch.make('trot', render_mode='rgb_array'); env.reset(seed=0); "
            "frame = env.render(); print(frame.shape, int(frame.std() > 1))")
    out = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["(480,", "640,", "3)", "1"]


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb (make test installs Debian's xvfb)")
def test_human_render_mode_opens_the_mujoco_viewer_where_a_display_exists(tmp_path):
    display = f":{os.getpid() % 500 + 100}"
    server = subprocess.Popen(["Xvfb", display, "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # the viewer's GLFW, not the EGL this process's mujoco chose (and told PyOpenGL of): a child that
        # inherits PYOPENGL_PLATFORM=egl hangs in the viewer, so the test passed or hung by test order
        environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
        environment["DISPLAY"] = display
        code = ("import numpy as np, skillswitch; env = skillswitch.make('trot', render_mode='human'); "
                "env.reset(seed=0); [env.step(np.zeros(12)) for _ in range(5)]; "
                "print(env._viewer.is_running()); env.close()")
        for _ in range(20):   # Xvfb takes a moment to accept clients
            out = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True,
                                 timeout=120)
            if out.returncode == 0:
                break
            time.sleep(0.5)
        assert out.returncode == 0, out.stderr
        assert out.stdout.split()[-1] == "True"
    finally:
        server.terminate()
        server.wait()


def test_a_run_log_writes_tensorboard_scalars_without_importing_torch(tmp_path):
    """tensorboardX would import torch (~3 s a training process) only to accept torch tensors."""
    code = ("import sys; from pathlib import Path; from skillswitch.learn.run_log import RunLog; "
            f"log = RunLog(Path({str(tmp_path)!r}), 'env_steps', 0, False, 10, 'step', 'x', progress_bar=False); "
            "log.write(5, {}, {'episode/return': 1.5}); log.close(); print('torch' in sys.modules); "
            "import torch; print(torch.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "torch"]   # not imported by the log, importable after it
    events = list((tmp_path / "tb").glob("events.out.tfevents.*"))
    assert len(events) == 1 and b"episode/return" in events[0].read_bytes()
    assert json.loads((tmp_path / "metrics.jsonl").read_text()) == {"env_steps": 5, "episode/return": 1.5}
