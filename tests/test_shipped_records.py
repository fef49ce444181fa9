"""The records shipped in policies/ say what the shipped files are and do.

Each record is checked against the files it describes or against a fresh evaluation:
every stored file hash against the file it names; every policy's `pipeline` stamp
against policies/pipeline.json; the composite's thresholds against the CMA-ES history
that found them; the estimator's sensor model against the default; and the experts',
the estimator's and the composite's evaluations against a rerun with the recorded
seed and episode count (evaluation is deterministic, so the experts and the estimator
reproduce their records exactly).
"""
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from skillswitch.config import to_dict
from skillswitch.evaluate.rollout import evaluate, evaluation_config
from skillswitch.policies.saved import BEHAVIOUR_FILES, load_policy
from skillswitch.tasks.goal import EXPERTS
from skillswitch.tasks.sensors import DEFAULT_NOISE, SensorConfig

SHIPPED = Path(__file__).resolve().parents[1] / "policies"
MULTISKILL, ESTIMATOR = SHIPPED / "multiskill", SHIPPED / "estimator"
RECORD = json.loads((SHIPPED / "pipeline.json").read_text())
STAGES = {row["name"]: row for row in RECORD["stages"]}
# each shipped folder: the file that says what it is, and the pipeline stage that made it
SHIPPED_POLICIES = {**{name: ("policy.json", f"expert/{name}") for name in EXPERTS},
                    "multiskill": ("multiskill.json", "multiskill"), "estimator": ("estimator.json", "estimator")}
COMPOSITE_FILES = ("gating.npz", "multiskill.json")


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def shipped_copy(run_path: str) -> Path:
    """The folder in policies/ that ships runs/<the pipeline's run>/policies/<name>, which a record names."""
    assert Path(run_path).parent == Path("runs") / RECORD["run"] / "policies", f"{run_path} is not of {RECORD['run']}"
    return SHIPPED / Path(run_path).name


def stored_hashes(metadata: str) -> dict[tuple[str, str], tuple[Path, str]]:
    """The file hashes `metadata` (a path below policies/) stores: (policy, file) -> (the file, its stored sha256)."""
    if metadata == "multiskill/multiskill.json":
        named = {name: (MULTISKILL / ref["path"], ref["sha256"]) for name, ref in read_json(MULTISKILL / "multiskill.json")["experts"].items()}
    elif metadata == "multiskill/config.yaml":
        config = yaml.safe_load((MULTISKILL / "config.yaml").read_text())
        named = {name: (shipped_copy(f"{config['experts']}/{name}"), files) for name, files in config["expert_sha256"].items()}
    else:
        sources = read_json(ESTIMATOR / "estimator.json")["data"]["policies"]
        named = {name: (shipped_copy(source["path"]), source["sha256"]) for name, source in sources.items()}
    return {(name, file): (folder / file, digest) for name, (folder, files) in named.items() for file, digest in files.items()}


@pytest.mark.parametrize("metadata", ["multiskill/multiskill.json", "multiskill/config.yaml", "estimator/estimator.json"])
def test_every_stored_hash_is_the_sha256_of_the_file_it_names(metadata):
    hashes = stored_hashes(metadata)
    hashed = {(name, file) for name in EXPERTS for file in BEHAVIOUR_FILES}
    if metadata == "estimator/estimator.json":   # trained on the composite's episodes too
        hashed |= {("multiskill", file) for file in COMPOSITE_FILES}
    assert set(hashes) == hashed
    stale = {f"{name}/{file}": digest for (name, file), (path, digest) in hashes.items() if sha256(path) != digest}
    assert stale == {}, f"{metadata} stores hashes its files no longer have"


@pytest.mark.parametrize("folder", sorted(SHIPPED_POLICIES))
def test_each_shipped_policy_names_the_run_and_stage_that_made_it(folder):
    metadata_file, stage = SHIPPED_POLICIES[folder]
    metadata = read_json(SHIPPED / folder / metadata_file)
    row = STAGES[stage]
    assert row["status"] == "done"
    assert metadata["pipeline"] == {"run": RECORD["run"], "commit": RECORD["commit"], "stage": stage,
                                    "stage_config_sha256": row["config_sha256"]}
    if folder != "estimator":   # a learner's env steps (the estimator learns from collected pairs)
        assert metadata["env_steps"] == row["env_steps"] > 0


def test_policies_holds_what_the_pipeline_shipped_and_its_record_adds_up():
    assert sorted(p.name for p in SHIPPED.iterdir() if p.is_dir()) == sorted(SHIPPED_POLICIES)
    names = [row["name"] for row in RECORD["stages"]]
    assert len(set(names)) == len(names)
    for k, row in enumerate(RECORD["stages"]):
        assert row["status"] == "done", row["name"]
        assert row["init_from"] is None or row["init_from"] in names[:k], row["name"]   # an earlier stage
    stage_s = sum(row["wall_clock_s"] for row in RECORD["stages"])
    assert stage_s <= RECORD["total_wall_clock_s"] < stage_s + 1.0


def test_the_composites_thresholds_are_the_last_cma_es_generations():
    from skillswitch.learn.switching import repair, to_search

    composite = read_json(MULTISKILL / "multiskill.json")
    generations = read_json(MULTISKILL / "cma_history.json")["generations"]
    search = yaml.safe_load((MULTISKILL / "config.yaml").read_text())["switch"]
    last = generations[-1]
    assert [g["generation"] for g in generations] == list(range(1, composite["cma_generations"] + 1))
    assert search["thresholds_from"] == "mean"
    assert (last["x1"], last["x2"]) == repair(to_search(last["mean"]), tuple(search["search_bounds"]), search["min_gap"])
    assert (composite["x1"], composite["x2"]) == (last["x1"], last["x2"])
    shipped_eval = read_json(MULTISKILL / "eval.json")
    assert (shipped_eval["x1"], shipped_eval["x2"]) == (last["x1"], last["x2"])
    # best_cost: the lowest candidate cost of any generation so far
    assert [g["best_cost"] for g in generations] == list(np.minimum.accumulate([g["generation_best_cost"] for g in generations]))


def test_the_estimator_was_trained_and_evaluated_with_the_default_sensor_noise():
    shipped_eval = read_json(ESTIMATOR / "eval.json")
    assert read_json(ESTIMATOR / "estimator.json")["data"]["sensors"] == to_dict(DEFAULT_NOISE)
    assert shipped_eval["sensors"] == to_dict(DEFAULT_NOISE)
    assert shipped_copy(shipped_eval["estimator"]) == ESTIMATOR


@pytest.mark.parametrize("skill", EXPERTS)
def test_an_experts_eval_json_is_what_its_weights_do(skill):
    shipped = read_json(SHIPPED / skill / "eval.json")
    assert shipped_copy(shipped["policy"]) == SHIPPED / skill
    policy = load_policy(SHIPPED / skill)
    config = evaluation_config(policy, skill, friction=shipped["friction"], push=shipped["push_n"],
                               yaw_rate=shipped.get("yaw_rate_command", 0.0))
    again = evaluate(config, policy.act, episodes=shipped["episodes"], seed=shipped["seed"])
    assert {**again, "policy": shipped["policy"]} == shipped


def robustness_settings(skill: str) -> dict[str, dict]:
    """What each of `skill`'s robustness.json entries changes from its eval.json, by entry name."""
    from skillswitch.ship import ROBUSTNESS_FRICTION, ROBUSTNESS_PUSH_N

    settings = {f"push_{ROBUSTNESS_PUSH_N:.0f}n": {"push_n": ROBUSTNESS_PUSH_N},
                f"friction_{ROBUSTNESS_FRICTION}": {"friction": ROBUSTNESS_FRICTION}}
    turns = load_policy(SHIPPED / skill).yaw_rate_command_range
    for rate in () if turns is None else (0.5 * turns[0], 0.5 * turns[1]):
        settings[f"yaw_rate_{rate:+.2f}"] = {"yaw_rate_command": rate}
    return settings


@pytest.mark.parametrize("skill", EXPERTS)
def test_each_robustness_entry_is_the_eval_json_setting_with_one_change(skill):
    shipped = read_json(SHIPPED / skill / "eval.json")
    robustness = read_json(SHIPPED / skill / "robustness.json")
    settings = robustness_settings(skill)
    assert set(robustness) == set(settings)
    unchanged = {k: shipped[k] for k in ("skill", "episodes", "seed", "push_n", "friction", "yaw_rate_command") if k in shipped}
    for name, entry in robustness.items():
        assert {k: entry[k] for k in unchanged} == {**unchanged, **settings[name]}, name


# one entry of each kind (a push, a slippery floor, a turn), on three experts
@pytest.mark.parametrize("skill, entry", [("bound", "push_50n"), ("pace", "friction_0.5"), ("trot", "yaw_rate_+0.50")])
def test_a_robustness_entry_is_what_the_weights_do(skill, entry):
    shipped = read_json(SHIPPED / skill / "robustness.json")[entry]
    policy = load_policy(SHIPPED / skill)
    config = evaluation_config(policy, skill, friction=shipped["friction"], push=shipped["push_n"],
                               yaw_rate=shipped["yaw_rate_command"])
    assert evaluate(config, policy.act, episodes=shipped["episodes"], seed=shipped["seed"]) == shipped


def test_the_estimators_eval_json_is_what_it_does():
    from skillswitch.evaluate.estimator import evaluate_estimator
    from skillswitch.policies.estimator import load_estimator

    shipped = read_json(ESTIMATOR / "eval.json")
    again = evaluate_estimator(load_estimator(ESTIMATOR), SHIPPED, episodes=shipped["episodes"], seed=shipped["seed"],
                               sensors=SensorConfig(**shipped["sensors"]))
    # the experts' rows bit for bit; the composite's to 2%: its larger products' sums are ordered
    # by the machine's BLAS, and 5,000 steps of a trajectory amplify the last bits (as below)
    experts = [g for g in shipped["gaits"] if g != "multiskill"]
    assert {g: again["gaits"][g] for g in experts} == {g: shipped["gaits"][g] for g in experts}
    for key, value in shipped["gaits"]["multiskill"].items():
        assert again["gaits"]["multiskill"][key] == pytest.approx(value, rel=0.02), key
    for gait, errors in shipped["gaits"].items():   # the claim it ships with: it beats leg odometry
        assert (np.array(errors["rmse"]) < 0.5 * np.array(errors["odometry_rmse"])).all(), gait


def test_the_composites_eval_json_is_what_it_does():
    """Not bit for bit: the composite's record was measured with more BLAS threads than one, whose
    sums the composite's larger products order differently, and a trajectory amplifies the difference."""
    from skillswitch.evaluate.multiskill import evaluate_multiskill
    from skillswitch.policies.multiskill import load_multiskill

    shipped = read_json(MULTISKILL / "eval.json")
    assert shipped_copy(shipped["policy"]) == MULTISKILL
    policy = load_multiskill(MULTISKILL)   # refuses experts whose files changed since it was shipped
    again = evaluate_multiskill(policy, episodes=shipped["episodes"], seed=shipped["seed"], push=shipped["push_n"],
                                friction=shipped["friction"])
    one_episode = 1.0 / shipped["episodes"]
    for key in ("goal_reach_rate", "goal_reach_rate_front", "fall_rate", "recovered_falls"):
        assert again[key] == pytest.approx(shipped[key], abs=one_episode + 1e-9), key
    assert abs(again["falls"] - shipped["falls"]) <= 1
    assert again["mean_time_to_goal_s"] == pytest.approx(shipped["mean_time_to_goal_s"], abs=0.1)
    for band, stats in shipped["bands"].items():
        assert again["bands"][band]["steps"] == pytest.approx(stats["steps"], rel=0.02), band
        assert again["bands"][band]["gait"] == stats["gait"], band
        assert again["bands"][band]["dominant_fraction"] == pytest.approx(stats["dominant_fraction"], abs=0.02), band
    assert again["objectives"] == pytest.approx(shipped["objectives"], rel=0.02)
