"""`skillswitch study` on tiny recipes (serial and on a local Ray, resume), `study summary`'s statistics
against hand-computed values, its evaluation and cache on the shipped policies, and bad input."""
import itertools
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_pipeline import write_recipes

from skillswitch.cli import main
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate import study_summary as summary_module
from skillswitch.evaluate.bars import BARS
from skillswitch.evaluate.statistics import (episodes_for_half_width, iqm, stratified_bootstrap_cis, summarize,
                                             wilson_half_width)
from skillswitch.evaluate.study_summary import SummarySettings, aggregate
from skillswitch.pipeline import recipe_sha256, stage_seed
from skillswitch.study import Study

SHIPPED = Path(__file__).resolve().parents[1] / "policies"
TINY = ["--stop-after", "expert/recovery", "--quiet"]


def one_line_error(capsys, match: str) -> None:
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1, err


def read(path: Path) -> dict:
    return json.loads(path.read_text())


# ---------------------------------------------------------------------- statistics, by hand
def test_iqm_is_the_hand_computed_one():
    assert iqm([4, 1, 3, 2]) == 2.5                  # a quarter cut from each end: mean of 2, 3
    assert iqm([1, 2, 3, 4, 100]) == 3.0             # int(5 / 4) = 1 cut each end: mean of 2, 3, 4
    assert iqm([1, 2, 3]) == 2.0 and iqm([7]) == 7.0   # fewer than four: nothing cut
    assert iqm(list(range(8))) == 3.5                # 2 cut each end: mean of 2..5


def test_the_stratified_bootstrap_matches_the_exact_bootstrap_distribution():
    # every one of the 5^5 equally likely resamples of five seeds: the exact bootstrap distributions of the
    # mean and of the IQM (the middle three of the five sorted); rliable's 2,000 resamples put each end of
    # the 95% interval between the exact 1.5 and 3.5 (96.5 and 98.5) percentiles
    values = [0.0, 1.0, 3.0, 7.0, 15.0]
    resamples = [sorted(values[i] for i in picks) for picks in itertools.product(range(5), repeat=5)]
    exact = {"mean": [np.mean(r) for r in resamples], "iqm": [np.mean(r[1:4]) for r in resamples]}
    quantile = lambda statistic, q: np.quantile(exact[statistic], q, method="inverted_cdf")
    intervals = stratified_bootstrap_cis(values)
    for statistic, (lo, hi) in intervals.items():
        assert quantile(statistic, 0.015) <= lo <= quantile(statistic, 0.035), statistic
        assert quantile(statistic, 0.965) <= hi <= quantile(statistic, 0.985), statistic
    assert intervals["mean"] == (1.0, 10.4)           # exact: 2.5% at 1.0, 97.5% at 10.4
    # two seeds 0 and 1: a resample's mean is 0, 0.5 or 1 with probability 1/4, 1/2, 1/4
    assert stratified_bootstrap_cis([0.0, 1.0])["mean"] == (0.0, 1.0)
    # stratified: each task's runs resampled within the task, so two constant tasks give a constant mean
    assert stratified_bootstrap_cis(np.array([[0.0, 10.0]] * 3)) == {"mean": (5.0, 5.0), "iqm": (5.0, 5.0)}
    assert stratified_bootstrap_cis([0.0, 0.0, 10.0, 10.0])["mean"] != (5.0, 5.0)   # one task: it varies


def test_the_bootstrap_is_the_same_on_every_call_and_leaves_numpys_global_rng_alone():
    values = [0.2, 0.9, 0.4, 0.7, 0.5, 0.1]
    np.random.seed(123)
    first = stratified_bootstrap_cis(values)
    after_first = np.random.random()
    np.random.seed(123)
    assert stratified_bootstrap_cis(values) == first and np.random.random() == after_first
    assert stratified_bootstrap_cis(values, seed=1) != first   # the interval is the seed's, not by chance fixed


def test_without_rliable_the_statistics_are_one_error_line_before_any_evaluation(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rliable", None)   # import rliable raises ImportError
    with pytest.raises(SkillswitchError, match=r"pip install 'skillswitch\[study\]'"):
        summarize([1.0, 2.0])
    root = shipped_study(tmp_path / "study")
    assert main(["study", "summary", str(root), "--quiet"]) == 2
    one_line_error(capsys, "pip install 'skillswitch[study]'")
    assert not (root / "seed-0" / "summary-eval.json").exists()


def test_a_metrics_interval_contains_its_mean_and_shrinks_with_more_seeds():
    few = summarize([1.0, 2.0, 3.0, 4.0])
    assert (few["mean"], few["iqm"]) == (2.5, 2.5) and few["per_seed"] == [1.0, 2.0, 3.0, 4.0]
    assert 1.0 <= few["ci95"][0] < 2.5 < few["ci95"][1] <= 4.0
    many = summarize([1.0, 2.0, 3.0, 4.0] * 6)
    assert many["mean"] == 2.5 and many["ci95"][0] < 2.5 < many["ci95"][1]
    assert many["ci95"][1] - many["ci95"][0] < 0.6 * (few["ci95"][1] - few["ci95"][0])   # ~1/sqrt(6)
    one = summarize([0.7])
    assert one["ci95"] == [0.7, 0.7] and one["iqm_ci95"] == [0.7, 0.7] and "one seed" in one["note"]
    partial = summarize([None, 2.0, 4.0])       # a seed without the metric is left out of the statistics
    assert partial["mean"] == 3.0 and partial["seeds_with_value"] == 2 and partial["per_seed"] == [None, 2.0, 4.0]
    assert summarize([None])["mean"] is None and summarize([None])["ci95"] is None


def test_the_default_episode_counts_give_a_rate_at_its_bar_an_interval_of_at_most_0_05():
    assert episodes_for_half_width(0.0) == 35          # Wilson at 0: z^2 / (2 (n + z^2)) <= 0.05
    for rate in (0.0, 0.03, 0.8, 0.95):
        n = episodes_for_half_width(rate)
        assert wilson_half_width(rate, n) <= 0.05 < wilson_half_width(rate, n - 1)
    # Wilson at 0.95: 83 episodes give +-0.04997, 82 give +-0.05031 (the normal approximation's 73 is too few)
    assert [episodes_for_half_width(rate) for rate in (0.03, 0.8, 0.95)] == [61, 245, 83]
    assert wilson_half_width(0.95, 83) == pytest.approx(0.049974, abs=1e-6)
    settings = SummarySettings()
    assert settings.expert_episodes == 83        # recovery >= 0.95 needs more than no falls' 35
    assert settings.goal_episodes == 245         # all goals >= 0.8 needs more than falls' 61 or goals ahead's 83


def test_bars_pass_and_fail_per_seed_on_a_synthetic_table():
    good = {"expert/gallop/contact_match": 0.66, "expert/trot/contact_match": 0.8, "expert/trot/speed_error": 0.19,
            "expert/gallop/speed": 2.0, "expert/trot/fall_rate": 0.0, "composite/fall_rate": 0.03,
            "switch/advantage_se": 2.5, "expert/recovery/recovery_rate": 0.95}
    bad = {"expert/gallop/contact_match": 0.64, "expert/trot/contact_match": 0.79, "expert/trot/speed_error": -0.21,
           "expert/gallop/speed": 1.99, "expert/trot/fall_rate": 0.01, "composite/fall_rate": 0.04,
           "switch/advantage_se": None, "expert/recovery/recovery_rate": 0.94}
    summary = aggregate([3, 9], [good, bad])
    assert summary["seeds"] == [3, 9] and set(summary["bars"]) == {bar.name for bar in BARS}
    for name in ("gallop: contact match", "trot: contact match", "trot: speed", "gallop: speed", "trot: no falls",
                 "composite: falls", "discovered pair beats (2, 5)", "recovery: gets up"):
        assert summary["bars"][name] == [True, False], name
        assert summary["bars_failed_on"][name] == [9]
    assert summary["bars"]["composite: goals ahead"] == [False, False]   # no value: no pass
    m = summary["metrics"]["expert/gallop/contact_match"]
    assert m["per_seed"] == [0.66, 0.64] and m["mean"] == pytest.approx(0.65) and m["iqm"] == pytest.approx(0.65)
    assert m["ci95"] == pytest.approx([0.64, 0.66])
    assert summary["metrics"]["switch/advantage_se"]["per_seed"] == [2.5, None]


# ---------------------------------------------------------------------- running a study
@pytest.fixture
def recipe(tmp_path):
    return write_recipes(tmp_path / "configs", media=False)


def test_a_serial_study_runs_a_pipeline_per_seed_and_resume_skips_the_finished(tmp_path, recipe, capsys):
    out = tmp_path / "study"
    assert main(["study", "--seeds", "0,1", "--out", str(out), "--recipe", str(recipe), *TINY]) == 0
    study = read(out / "study.json")
    assert study["seeds"] == [0, 1] and study["recipe"] == str(recipe.resolve()) and study["executor"] == "serial"
    assert study["recipe_sha256"] == recipe_sha256(recipe) and study["started"] <= study["ended"]
    assert [(r["seed"], r["run"], r["status"], r["error"]) for r in study["runs"]] == \
        [(0, "seed-0", "stopped", None), (1, "seed-1", "stopped", None)]
    for seed in (0, 1):
        record = read(out / f"seed-{seed}" / "pipeline.json")
        rows = {row["name"]: row for row in record["stages"]}
        assert record["seed"] == seed and rows["expert/recovery"]["status"] == "done"
        assert rows["expert/recovery"]["seed"] == stage_seed(seed, "expert/recovery")
        assert rows["expert/trot"]["status"] == "pending"
    # seed 1 cut short in its stage: --resume skips seed 0 and finishes seed 1 from its checkpoint
    stage = out / "seed-1" / "stages" / "expert-recovery.json"
    stage.write_text(json.dumps({**read(stage), "status": "running"}))
    cut = read(out / "seed-1" / "pipeline.json")
    cut["stages"] = [{**row, "status": "running"} if row["name"] == "expert/recovery" else row for row in cut["stages"]]
    (out / "seed-1" / "pipeline.json").write_text(json.dumps(cut))
    seed0 = (out / "seed-0" / "pipeline.json").read_bytes()
    capsys.readouterr()
    assert main(["study", "--seeds", "0,1", "--out", str(out), "--recipe", str(recipe), "--resume",
                 "--stop-after", "expert/recovery"]) == 0
    said = capsys.readouterr().out
    assert "seed 0: stopped already, skipped" in said and "seed 1: stopped" in said
    assert (out / "seed-0" / "pipeline.json").read_bytes() == seed0
    assert [r["status"] for r in read(out / "study.json")["runs"]] == ["stopped", "stopped"]
    steps = [json.loads(line)["env_steps"] for line in (out / "seed-1" / "experts" / "recovery" / "metrics.jsonl").open()]
    assert steps == [100, 200]   # resumed, not retrained
    # the study's recipe and seeds are its own: others are refused, even with --resume
    other = yaml.safe_load((recipe.parent / "trot.yaml").read_text())
    other["train"]["steps"] = 300
    (recipe.parent / "trot.yaml").write_text(yaml.safe_dump(other))
    for argv, match in [(["--seeds", "0,1", "--resume"], "is a study of another recipe"),
                        (["--seeds", "0,2", "--resume"], "is a study of seeds 0,1, not 0,2"),
                        (["--seeds", "0,1"], "already holds a study; pass --resume")]:
        assert main(["study", *argv, "--out", str(out), "--recipe", str(recipe), *TINY]) == 2
        one_line_error(capsys, match)


# ray.init starts its processes with subprocess (fork + exec at once), which Python flags under JAX.
@pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning")
def test_a_study_on_a_local_ray_runs_each_seed_as_a_task(tmp_path, recipe):
    pytest.importorskip("ray")
    assert yaml.safe_load(recipe.read_text())["workers"] == 1   # a seed asks for 1 CPU: both run at once
    out = tmp_path / "study"
    assert main(["study", "--seeds", "4,5", "--out", str(out), "--recipe", str(recipe), "--executor", "ray",
                 *TINY]) == 0
    study = read(out / "study.json")
    assert study["executor"] == "ray" and [r["status"] for r in study["runs"]] == ["stopped", "stopped"]
    assert all(r["host"] == os.uname().nodename for r in study["runs"])
    pids = {read(out / f"seed-{s}" / "stages" / "expert-recovery.json")["pid"] for s in (4, 5)}
    assert os.getpid() not in pids and len(pids) == 2     # two Ray workers, one a seed
    for seed in (4, 5):
        assert read(out / f"seed-{seed}" / "pipeline.json")["seed"] == seed


def test_bad_input_is_one_line_and_a_nonzero_exit(tmp_path, recipe, capsys):
    out = tmp_path / "study"
    for seeds, match in [("", "expected integers >= 0"), ("0,a", "expected integers >= 0"),
                         ("0,-1", "must be integers >= 0, got -1"), ("1,2,1", "seed 1 is given twice")]:
        assert main(["study", "--seeds", seeds, "--out", str(out), "--recipe", str(recipe), *TINY]) == 2
        one_line_error(capsys, match)
    assert main(["study", "--seeds", "0", "--quiet"]) == 2
    one_line_error(capsys, "study needs --out")
    assert main(["study", "--seeds", "0", "--out", str(out), "--recipe", str(recipe), "--resume", *TINY]) == 2
    one_line_error(capsys, "nothing to resume")
    assert main(["study", "--seeds", "0", "--out", str(out), "--recipe", str(recipe), "--stop-after", "bogus"]) == 2
    one_line_error(capsys, "unknown stage 'bogus'")
    with pytest.raises(SystemExit, match="2"):
        main(["study", "--seeds", "0", "--out", str(out), "--executor", "process"])
    one_line_error(capsys, "invalid choice: 'process'")
    with pytest.raises(SkillswitchError, match="unknown study executor 'process'"):
        Study(out, [0], recipe, executor="process")
    (out / "seed-0").mkdir(parents=True)          # a pipeline run that is no study's
    (out / "seed-0" / "pipeline.json").write_text("{}")
    assert main(["study", "--seeds", "0", "--out", str(out), "--recipe", str(recipe), *TINY]) == 2
    one_line_error(capsys, "already holds a pipeline run (seed-0) but no study")
    for target, match in [(tmp_path / "nowhere", "holds no study"), (out, "holds no study")]:
        assert main(["study", "summary", str(target)]) == 2
        one_line_error(capsys, match)
    assert not (out / "study.json").exists()


# ---------------------------------------------------------------------- summary of real policies
def shipped_study(root: Path) -> Path:
    """A study of seeds 0 and 1 whose seed 0 is the shipped set (its policies and pipeline.json) and whose
    seed 1 is cut short."""
    (root / "seed-0").mkdir(parents=True)
    (root / "seed-0" / "policies").symlink_to(SHIPPED)
    shutil.copyfile(SHIPPED / "pipeline.json", root / "seed-0" / "pipeline.json")
    cut = read(SHIPPED / "pipeline.json")
    cut["stages"][-1]["status"] = "running"
    (root / "seed-1").mkdir()
    (root / "seed-1" / "pipeline.json").write_text(json.dumps(cut))
    runs = [{"seed": s, "run": f"seed-{s}", "status": "stopped", "error": None} for s in (0, 1)]
    (root / "study.json").write_text(json.dumps({"seeds": [0, 1], "recipe_sha256": "x", "runs": runs}))
    return root


def test_summary_evaluates_each_finished_seed_once_and_says_one_seed_has_no_interval(tmp_path, capsys, monkeypatch):
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import load_policy

    root = shipped_study(tmp_path / "study")
    assert main(["study", "summary", str(root), "--episodes", "2", "--eval-seed", "77", "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["seeds"] == [0] and summary["study"]["not_finished"] == [1]
    assert set(summary) >= {"seeds", "metrics", "bars"} and all(len(v) == 1 for v in summary["bars"].values())
    metrics = summary["metrics"]
    for name, m in metrics.items():
        assert set(m) >= {"per_seed", "mean", "iqm", "ci95"} and len(m["per_seed"]) == 1, name
        assert m["mean"] is None or m["ci95"] == [m["mean"], m["mean"]], name
    trot = load_policy(SHIPPED / "trot")
    config = evaluation_config(trot, "trot")
    again = evaluate(config, trot.act, episodes=2, seed=77)
    assert metrics["expert/trot/contact_match"]["mean"] == pytest.approx(again["contact_match"])
    assert metrics["expert/trot/speed_error"]["mean"] == pytest.approx(again["mean_forward_speed"] - config.target_speed)
    composite = read(SHIPPED / "multiskill" / "multiskill.json")
    assert (metrics["switch/x1"]["mean"], metrics["switch/x2"]["mean"]) == (composite["x1"], composite["x2"])
    assert metrics["switch/advantage_se"]["mean"] is not None and 0 < metrics["estimator/rmse_forward"]["mean"] < 1
    for key in ("composite", "baseline"):
        assert 0 <= metrics[f"{key}/goal_reach"]["mean"] <= 1 and f"{key}/lead_far" in metrics
    for row in read(SHIPPED / "pipeline.json")["stages"]:
        assert metrics[f"wall_clock_s/{row['name']}"]["per_seed"] == [row["wall_clock_s"]]
    assert read(root / "study-summary.json")["metrics"] == metrics and (root / "study.png").stat().st_size > 10000
    cache = read(root / "seed-0" / "summary-eval.json")
    assert cache["key"]["settings"] == {"expert_episodes": 2, "goal_episodes": 2, "estimator_episodes": 2, "seed": 77}
    # a rerun reads the cache (evaluating anything would raise); other settings evaluate again
    def no_evaluation(*args):
        raise AssertionError("evaluated again")
    monkeypatch.setattr(summary_module, "_expert_metrics", no_evaluation)
    assert main(["study", "summary", str(root), "--episodes", "2", "--eval-seed", "77", "--quiet"]) == 0
    table = capsys.readouterr().out
    assert "1 finished seed: 0 (one seed: each interval is [v, v])" in table and "composite: goals ahead" in table
    with pytest.raises(AssertionError, match="evaluated again"):
        main(["study", "summary", str(root), "--episodes", "2", "--eval-seed", "78", "--quiet"])


def test_the_report_page_shows_a_studys_bars_and_statistics():
    from skillswitch.evaluate.report_page import _study_section

    summary = aggregate([0, 1], [{"composite/fall_rate": 0.02}, {"composite/fall_rate": 0.06}])
    page = "\n".join(_study_section(summary))
    assert "Across training seeds (2: 0, 1)" in page and "<td>composite: falls</td><td>1 / 2</td><td>1</td>" in page
    assert "<td>composite/fall_rate</td><td>0.04</td>" in page and 'src="study.png"' in page
