"""`skillswitch pipeline` end to end on tiny recipes: record, resume, a changed recipe, kill -9, errors."""
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
import yaml

from skillswitch import jsonio
from skillswitch.cli import main
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.rollout import evaluate, evaluation_config
from skillswitch.pipeline import Pipeline, run_pipeline, stage_seed
from skillswitch.policies.saved import load_policy, policy_files_sha256
from skillswitch.ship import EXPERT_EPISODE_MEDIA
from skillswitch.tasks.goal import EXPERTS

EXPERT = {"train": {"steps": 200, "epoch_steps": 100, "warmup_steps": 100, "num_envs": 2, "updates_per_call": 10},
          "sac": {"hidden": [32, 32], "batch_size": 32}}
COMPOSITE = {"train": {"steps": 160, "epoch_steps": 40, "warmup_steps": 0, "num_envs": 2, "updates_per_call": 10},
             "goal": {"episode_steps": 40, "observe_thresholds": True},
             "sac": {"hidden": [32, 32], "batch_size": 32},
             "composite": {"gating_hidden": [32, 32], "exploration_segment_s": [0.1, 0.3]},
             "switch": {"population": 4, "schedule": "after_training", "train_uniform_fraction": 1.0,
                        "fixed_episodes": True, "generations": 2, "candidate_fitness": "rollout", "eval_episodes": 1,
                        "fitness": "r_task", "executor": "serial"}}
ESTIMATOR = {"train": {"pairs": 1200, "robots": 2, "validation_robots": 1, "epochs": 2, "hidden": [16, 16],
                       "batch_size": 128}}
RUN_STAGES = [*(f"expert/{n}" for n in EXPERTS[:-1]), "expert/gallop/stage1", "expert/gallop/stage2", "expert/gallop",
              "multiskill",
              "estimator", "report"]


def write_recipes(folder, media: bool = True, workers: int = 1):
    """Tiny recipes for every stage; the gallop in three stages (each earlier stage a recipe of its own).
    `media` False: the policies ship without their episodes' footfalls, videos and showcase (a test of
    the run's wiring, not of its media).  `workers` 1: the composite's landscape runs in this process,
    whose composite is compiled already, not in two spawned workers that import and compile it again."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in EXPERTS:
        (folder / f"{name}.yaml").write_text(yaml.safe_dump(EXPERT))
    (folder / "pace.yaml").write_text(yaml.safe_dump({**EXPERT, "train": {**EXPERT["train"], "seed": 3}}))
    (folder / "gallop.yaml").write_text(yaml.safe_dump(
        {**EXPERT, "train": {**EXPERT["train"], "steps": 100, "warmup_steps": 0,
                             "init_from": str(folder / "gallop-stage2.yaml")}}))
    (folder / "gallop-stage2.yaml").write_text(yaml.safe_dump(
        {**EXPERT, "train": {**EXPERT["train"], "steps": 60, "warmup_steps": 0,
                             "init_from": str(folder / "gallop-stage1.yaml")}}))
    (folder / "gallop-stage1.yaml").write_text(yaml.safe_dump(EXPERT))
    (folder / "multiskill.yaml").write_text(yaml.safe_dump(COMPOSITE))
    (folder / "estimator.yaml").write_text(yaml.safe_dump(ESTIMATOR))
    config = folder / "pipeline.yaml"
    config.write_text(yaml.safe_dump({"estimator": "estimator.yaml", "report_episodes": 1,
                                      "video_seconds": 0.2 if media else 0.0, "showcase_seconds": 1.0 if media else 0.0,
                                      "report_quick": True, "calibration_seconds": 0.2, "landscape_episodes": 2,
                                      "workers": workers}))
    return config


def stage_rows(record):
    return {s["name"]: s for s in record["stages"]}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    config = write_recipes(root / "configs")
    out = root / "run"
    record = run_pipeline(out, config, progress_bar=False)
    return root, config, out, record


def test_one_command_trains_and_ships_every_policy_and_records_each_stage(finished):
    root, config, out, record = finished
    rows = stage_rows(record)
    assert list(rows) == RUN_STAGES and all(s["status"] == "done" for s in record["stages"])
    assert record["run"] == "run" and len(record["config_sha256"]) == 64 and record["started"]
    # no --seed: every stage trains with its recipe's seed (the config's default where it sets none)
    assert record["seed"] is None and rows["report"]["seed"] is None and rows["multiskill"]["cma_seed"] == 0
    assert {n: r["seed"] for n, r in rows.items() if n != "report"} == {n: 3 if n == "expert/pace" else 0
                                                                        for n in RUN_STAGES[:-1]}
    assert yaml.safe_load((out / "experts" / "pace" / "config.yaml").read_text())["train"]["seed"] == 3
    assert json.loads((out / "pipeline.json").read_text()) == record
    for name in EXPERTS[:-1]:
        assert rows[f"expert/{name}"]["env_steps"] == 200 and rows[f"expert/{name}"]["updates"] == 100
        assert rows[f"expert/{name}"]["init_from"] is None
    # the gallop's three stages: each a row of its own, named by the next one's init_from
    assert [rows[f"expert/gallop{s}"]["init_from"] for s in ("/stage1", "/stage2", "")] == \
        [None, "expert/gallop/stage1", "expert/gallop/stage2"]
    assert [rows[f"expert/gallop{s}"]["env_steps"] for s in ("/stage1", "/stage2", "")] == [200, 60, 100]
    assert rows["multiskill"]["env_steps"] == 160 and rows["multiskill"]["updates"] > 0
    assert all(s["wall_clock_s"] > 0 for s in record["stages"])
    # the machine measured at the session's start and end; every time also as the reference machine's
    calibration = record["calibration"]
    assert [c["when"] for c in calibration] == ["start", "end"]
    assert all(c["mj_step_policy_steps_per_s"] > 100 and c["fp32_matmul_gflops"] > 1 for c in calibration)
    rate = sum(c["mj_step_policy_steps_per_s"] for c in calibration) / 2
    for row in record["stages"]:
        assert row["reference_wall_clock_s"] == round(row["wall_clock_s"] * rate / 1500, 1)
    assert record["total_wall_clock_s"] >= sum(s["wall_clock_s"] for s in record["stages"]) * 0.99
    shipped = out / "policies"
    for name in EXPERTS:   # each eval.json is the shipped policy's deterministic evaluation, rerun here
        ev = json.loads((shipped / name / "eval.json").read_text())
        policy = load_policy(shipped / name)
        again = evaluate(evaluation_config(policy, name), policy.act, episodes=ev["episodes"], seed=ev["seed"])
        assert ev["episodes"] == 1 and {k: v for k, v in ev.items() if k != "policy"} == json.loads(jsonio.dumps(again))
    for folder in [*(shipped / name for name in EXPERTS), shipped / "multiskill"]:   # their episodes' media
        assert all((folder / n).stat().st_size > 1000 for n in ("footfalls.png", "video.mp4")), folder
    composite = json.loads((shipped / "multiskill" / "multiskill.json").read_text())
    assert composite["objective"] == "r_task" and composite["cma_generations"] == 2
    # searched after training, the policy fixed: its landscape ships beside it, on its own objective
    history = json.loads((shipped / "multiskill" / "cma_history.json").read_text())["generations"]
    assert (composite["x1"], composite["x2"]) == (history[-1]["x1"], history[-1]["x2"])
    sweep = json.loads((shipped / "multiskill" / "sweep.json").read_text())
    cells = [(c["x1"], c["x2"]) for c in sweep["cells"]]
    assert sweep["objective"] == "r_task" and sweep["episodes"] == 2 and sweep["reference"] == [2.0, 5.0]
    assert cells[:2] == [(2.0, 5.0), (composite["x1"], composite["x2"])] and len(cells) == 2 + 23   # 23 grid cells with x1 < x2
    assert sweep["cells"][0]["paired_se"] == 0.0 and (shipped / "multiskill" / "landscape.png").stat().st_size > 10000
    hashes = yaml.safe_load((out / "multiskill" / "config.yaml").read_text())["expert_sha256"]
    assert set(hashes) == set(EXPERTS)
    est = json.loads((shipped / "estimator" / "eval.json").read_text())
    assert set(est["gaits"]) == {*EXPERTS, "multiskill"}
    assert "<html" in (out / "report" / "index.html").read_text().lower()


def test_ship_copies_a_finished_run_into_policies_each_policy_naming_the_run(finished, tmp_path, capsys):
    import shutil

    from skillswitch.policies.multiskill import load_multiskill

    root, config, out, _ = finished
    record = json.loads((out / "pipeline.json").read_text())
    rows = stage_rows(record)
    dest = tmp_path / "policies"
    (dest / "trot").mkdir(parents=True)
    (dest / "trot" / "stale.txt").write_text("from another run")
    (dest / "notes").mkdir()
    (dest / "notes" / "keep.txt").write_text("not a policy of the run")
    assert main(["ship", "pipeline", "--run", str(out), "--out", str(dest)]) == 0
    assert "wrote" in capsys.readouterr().out
    for name, metadata in [*((n, "policy.json") for n in EXPERTS), ("multiskill", "multiskill.json"),
                           ("estimator", "estimator.json")]:
        stage = name if name in ("multiskill", "estimator") else f"expert/{name}"
        stamp = json.loads((dest / name / metadata).read_text())["pipeline"]
        assert stamp == {"run": "run", "commit": record["commit"], "stage": stage,
                         "stage_config_sha256": rows[stage]["config_sha256"]}
        assert sorted(p.name for p in (dest / name).iterdir()) == sorted(p.name for p in (out / "policies" / name).iterdir())
    assert (dest / "trot" / "policy.npz").read_bytes() == (out / "policies" / "trot" / "policy.npz").read_bytes()
    assert not (dest / "trot" / "stale.txt").exists() and (dest / "notes" / "keep.txt").exists()
    assert json.loads((dest / "pipeline.json").read_text()) == record
    assert not [p.name for p in dest.iterdir() if p.name.startswith(".")]
    composite = load_multiskill(dest / "multiskill")   # its expert hashes follow the stamped experts
    assert {n: e.path.resolve() for n, e in composite.experts.items()} == {n: (dest / n).resolve() for n in EXPERTS}
    # so do the hashes the composite's training config and the estimator keep of the policies they were built on
    trained_on = yaml.safe_load((dest / "multiskill" / "config.yaml").read_text())["expert_sha256"]
    assert trained_on == {n: policy_files_sha256(dest / n) for n in EXPERTS}
    data = json.loads((dest / "estimator" / "estimator.json").read_text())["data"]["policies"]
    assert {n: ref["sha256"] for n, ref in data.items() if n in EXPERTS} == trained_on
    assert data["multiskill"]["sha256"] == {f: hashlib.sha256((dest / "multiskill" / f).read_bytes()).hexdigest()
                                            for f in ("gating.npz", "multiskill.json")}
    # an unfinished run, or none, ships nothing
    half = tmp_path / "half"
    shutil.copytree(out, half, ignore=shutil.ignore_patterns("experts", "superseded", "report", "stages"))
    cut = {**record, "stages": [{**row, "status": "running"} if row["name"] == "estimator" else row
                                for row in record["stages"]]}
    (half / "pipeline.json").write_text(json.dumps(cut))
    before = sorted(str(p) for p in dest.rglob("*"))
    for run, match in [(half, "is not finished: estimator \\(running\\)"), (tmp_path / "nowhere", "does not exist")]:
        assert main(["ship", "pipeline", "--run", str(run), "--out", str(dest)]) == 2
        err = capsys.readouterr().err
        assert re.search(match, err) and err.count("\n") == 1, err
    assert sorted(str(p) for p in dest.rglob("*")) == before


def test_resume_retrains_a_changed_recipe_and_what_is_built_on_it_only(finished, capsys):
    root, config, out, record = finished
    before = stage_rows(record)
    again = run_pipeline(out, config, resume=True, progress_bar=False)   # nothing changed: nothing runs
    assert stage_rows(again) == before   # each stage's reference time too: the session that ran it gave it
    assert [c["when"] for c in again["calibration"]] == ["start", "end"] * 2
    assert again["total_reference_wall_clock_s"] > record["total_reference_wall_clock_s"]
    pace = yaml.safe_load((root / "configs" / "pace.yaml").read_text())
    pace["train"]["steps"] = 300
    (root / "configs" / "pace.yaml").write_text(yaml.safe_dump(pace))
    capsys.readouterr()
    after = stage_rows(run_pipeline(out, config, resume=True, progress_bar=False))
    said = capsys.readouterr().out
    assert "recipe changed for expert/pace: retraining expert/pace, multiskill, estimator, report" in said
    assert after["expert/pace"]["env_steps"] == 300
    assert after["expert/pace"]["config_sha256"] != before["expert/pace"]["config_sha256"]
    for name in ("expert/trot", "expert/gallop", "expert/gallop/stage1", "expert/gallop/stage2"):
        assert after[name] == before[name]
    assert after["multiskill"]["config_sha256"] != before["multiskill"]["config_sha256"]
    superseded = sorted(p.name for p in (out / "superseded").iterdir())
    assert [p.split("-")[0] for p in superseded] == ["estimator", "expert", "multiskill", "report"]


def test_a_run_seed_derives_each_stages_seeds_and_a_run_keeps_its_seed(tmp_path, capsys):
    import numpy as np

    config = write_recipes(tmp_path / "configs", media=False)
    weights = {}
    for seed in (7, 8):
        record = run_pipeline(tmp_path / f"seed{seed}", config, progress_bar=False, stop_after="expert/recovery",
                              seed=seed)
        with np.load(tmp_path / f"seed{seed}" / "policies" / "recovery" / "policy.npz") as policy:
            weights[seed] = {k: policy[k] for k in policy.files}
    shipped = tmp_path / "seed8" / "policies" / "recovery"   # shipped without media (video_seconds 0)
    assert (shipped / "eval.json").is_file() and not any((shipped / n).exists() for n in EXPERT_EPISODE_MEDIA)
    rows = stage_rows(record)   # seed 8's
    assert record["seed"] == 8 and rows["report"]["seed"] is None
    assert {n: r["seed"] for n, r in rows.items() if n != "report"} == {n: stage_seed(8, n) for n in rows if n != "report"}
    assert rows["multiskill"]["cma_seed"] == stage_seed(8, "multiskill/cma-es") != rows["multiskill"]["seed"]
    assert len({r["seed"] for r in rows.values()}) == len(rows)   # a seed of its own for every stage
    assert stage_seed(7, "expert/recovery") == 368252650   # the derivation is fixed: a seed names one run
    ran = yaml.safe_load((tmp_path / "seed8" / "experts" / "recovery" / "config.yaml").read_text())
    assert ran["train"]["seed"] == stage_seed(8, "expert/recovery")
    assert weights[7].keys() == weights[8].keys()
    assert not all(np.array_equal(weights[7][k], weights[8][k]) for k in weights[7])
    # a run has one seed: --resume takes it, another one is refused
    resumed = Pipeline(tmp_path / "seed8", config, resume=True)
    assert resumed.seed == 8 and resumed.shas == {r["name"]: r["config_sha256"] for r in record["stages"]}
    unseeded = tmp_path / "unseeded"   # a run started without --seed
    unseeded.mkdir()
    (unseeded / "pipeline.json").write_text(json.dumps({**record, "seed": None}))
    for out, seed, started in [(tmp_path / "seed8", "9", "--seed 8"), (unseeded, "8", "no --seed")]:
        assert main(["pipeline", "--out", str(out), "--config", str(config), "--resume", "--seed", seed, "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"was started with {started}, not --seed {seed}: a run has one seed" in err and err.count("\n") == 1, err


def test_the_help_documents_the_seed(capsys):
    with pytest.raises(SystemExit):
        main(["pipeline", "--help"])
    assert "--seed S" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="2"):
        main(["pipeline", "--out", "unused", "--seed", "-1"])
    err = capsys.readouterr().err
    assert "--seed" in err and err.count("\n") == 1, err


def test_kill_9_in_a_stage_then_resume_finishes_it_without_redoing_steps(tmp_path):
    config = write_recipes(tmp_path / "configs", media=False)
    out = tmp_path / "run"
    stage = out / "stages" / "expert-recovery.json"
    proc = subprocess.Popen([sys.executable, "-m", "skillswitch.cli", "pipeline", "--out", str(out), "--config",
                             str(config), "--quiet", "--stop-after", "expert/recovery"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:   # killed after the first epoch
        if stage.is_file() and json.loads(stage.read_text()).get("env_steps", 0) > 0:
            break
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert json.loads(stage.read_text())["status"] == "running"
    rows = stage_rows(run_pipeline(out, config, resume=True, progress_bar=False, stop_after="expert/recovery"))
    assert rows["expert/recovery"]["status"] == "done" and rows["expert/recovery"]["env_steps"] == 200
    assert rows["expert/trot"]["status"] == "pending"
    steps = [json.loads(line)["env_steps"] for line in (out / "experts" / "recovery" / "metrics.jsonl").open()]
    assert steps == [100, 200]


def test_the_experts_run_as_parallel_ray_tasks(tmp_path):
    pytest.importorskip("ray")
    config = write_recipes(tmp_path / "configs", media=False, workers=2)
    out = tmp_path / "run"
    rows = stage_rows(run_pipeline(out, config, executor="ray", progress_bar=False, stop_after="experts"))
    assert all(rows[f"expert/{n}"]["status"] == "done" for n in EXPERTS) and rows["multiskill"]["status"] == "pending"
    assert rows["expert/trot"]["env_steps"] == 200 and (out / "policies" / "trot" / "eval.json").is_file()
    pids = {json.loads((out / "stages" / f"expert-{n}.json").read_text())["pid"] for n in EXPERTS}
    assert os.getpid() not in pids and len(pids) == 2       # two Ray workers on the local 2-CPU Ray


def test_bad_input_is_one_line(tmp_path, capsys):
    config = write_recipes(tmp_path / "configs")
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"experts_dir": "x"}))
    missing = tmp_path / "missing.yaml"
    missing.write_text(yaml.safe_dump({"composite": "nowhere.yaml"}))
    for argv, match in [
        (["--config", str(bad)], "unknown PipelineConfig key"),
        (["--config", str(missing)], "does not exist"),
        (["--config", str(config), "--resume"], "nothing to resume"),
        (["--config", str(config), "--stop-after", "bogus"], "unknown stage 'bogus'"),
    ]:
        assert main(["pipeline", "--out", str(tmp_path / "run"), *argv, "--quiet"]) == 2
        err = capsys.readouterr().err
        assert match in err and err.count("\n") == 1, err
    (tmp_path / "run").mkdir(exist_ok=True)
    (tmp_path / "run" / "pipeline.json").write_text("{cut")
    with pytest.raises(SkillswitchError, match="already holds a pipeline run"):
        Pipeline(tmp_path / "run", config)
    with pytest.raises(SkillswitchError, match="not a pipeline record"):
        Pipeline(tmp_path / "run", config, resume=True)
