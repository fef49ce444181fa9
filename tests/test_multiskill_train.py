"""`skillswitch train-multiskill` end to end on a tiny budget: the composite learns the gating only,
CMA-ES generations move the thresholds, candidates' fitness depends on their thresholds on every
executor, and --resume continues exactly."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from skillswitch.config import recipe
from skillswitch.errors import SkillswitchError
from skillswitch.learn import sac
from skillswitch.learn.multiskill import MultiSkillTrainee, multiskill_run_config, train_multiskill
from skillswitch.learn.executors import make_executor
from skillswitch.learn.fitness import BranchAndTrainFitness, Candidate, RolloutFitness, goal_objectives
from skillswitch.learn.switching import score_candidate
from skillswitch.npzio import load_npz
from skillswitch.policies.composite import unpack_expert_gaussians
from skillswitch.policies.multiskill import load_multiskill
from skillswitch.tasks.goal import COMPONENTS, EXPERTS, goal_config, relabel

TINY = {"train": {"epoch_steps": 80, "warmup_steps": 0, "num_envs": 2, "updates_per_call": 10, "steps": 160},
        "goal": {"episode_steps": 40},
        "sac": {"hidden": [32, 32], "batch_size": 32},
        "composite": {"gating_hidden": [32, 32], "expert_exploration": 0.3, "exploration_segment_s": [0.1, 0.3]},
        "switch": {"population": 4, "rl_iterations_per_generation": 1, "candidate_updates": 4, "eval_episodes": 1}}


@pytest.fixture
def tiny_config(tmp_path):
    path = tmp_path / "multiskill.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


@pytest.fixture
def wiring_config(tmp_path):
    """TINY with no CMA-ES generation in its 80 steps, for the tests of what the composite's experts
    observe: a generation there compiles and runs four candidates' learners that they never look at."""
    path = tmp_path / "multiskill-wiring.yaml"
    path.write_text(yaml.safe_dump({**TINY, "switch": {**TINY["switch"], "rl_iterations_per_generation": 1000}}))
    return path


def one_step(trainee, actions):
    """One step of the trainee's task through the episode runner, as training takes it."""
    from skillswitch.tasks.runner import run

    steps = []
    run(trainee.task, lambda obs, t: actions, 1, on_step=steps.append)
    return steps[0]


def test_training_exports_the_composite_logs_expert_weights_runs_cma_es_and_resumes_exactly(
        tmp_path, random_experts_dir, tiny_config):
    run, resumed = tmp_path / "run", tmp_path / "resumed"
    summary = train_multiskill(multiskill_run_config(random_experts_dir, tiny_config), run, progress_bar=False)
    assert summary["train/updates"] == 130  # updates start once the buffer holds one batch of 32
    weights = [summary[f"experts/mean_weight/{name}"] for name in EXPERTS]
    assert sum(weights) == pytest.approx(1.0, abs=1e-4) and min(weights) > 0
    history = json.loads((run / "cma_history.json").read_text())["generations"]
    assert [g["generation"] for g in history] == [1, 2]
    assert all(g["x1"] < g["x2"] and len(g["candidates"]) == 4 for g in history)
    assert all(x1 < x2 for g in history for x1, x2, _ in g["candidates"])
    policy = load_multiskill(run)
    assert (policy.metadata["x1"], policy.metadata["x2"]) == (history[-1]["x1"], history[-1]["x2"])
    assert policy.metadata["cma_generations"] == 2
    assert sum(size for _, size in policy.metadata["gating_observation_layout"]) == len(policy.gating_input)
    assert "softmax" in policy.metadata["composition"]
    mean, log_std, w = policy.gaussian(np.zeros((3, 31), np.float32))
    assert mean.shape == (3, 12) and w.shape == (3, 5)
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["switch/generation"] for r in rows] == [1, 2] and "goal/distance" in rows[-1]
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert set(saved["expert_sha256"]) == set(EXPERTS) and saved["goal"]["clocks"]["gallop"]["period"] == 0.36

    # stopped after the first epoch and resumed on another executor, it ends where the run above did
    train_multiskill(multiskill_run_config(random_experts_dir, tiny_config, steps=80), resumed, progress_bar=False)
    # the checkpoint leaves out the experts' outputs its replay kept (they are computed again on resume)
    from skillswitch.learn.run_checkpoints import latest_checkpoint

    saved = load_npz(latest_checkpoint(resumed) / "replay.npz")
    assert "obs" in saved and not {"actor_inputs", "next_actor_inputs"} & set(saved)
    train_multiskill(multiskill_run_config(random_experts_dir, tiny_config, executor="process"), resumed, resume=True,
                     progress_bar=False)
    a, b = load_npz(run / "gating.npz"), load_npz(resumed / "gating.npz")
    for k in a:
        np.testing.assert_allclose(a[k], b[k], atol=1e-6)
    assert (json.loads((run / "cma_history.json").read_text())
            == json.loads((resumed / "cma_history.json").read_text()))


def test_a_run_starts_from_a_shipped_composites_gating_with_fresh_critics(tmp_path, random_experts_dir):
    import shutil

    observing = {**TINY, "goal": {**TINY["goal"], "observe_thresholds": True}}
    first = tmp_path / "first.yaml"
    first.write_text(yaml.safe_dump(observing))
    run = tmp_path / "run"
    train_multiskill(multiskill_run_config(random_experts_dir, first, steps=80), run, progress_bar=False)
    shipped = tmp_path / "shipped"     # beside the run: the experts' relative paths hold
    shipped.mkdir()
    for name in ("gating.npz", "multiskill.json"):
        shutil.copy2(run / name, shipped / name)
    # no update in one epoch (all of it warm-up): the new run's gating is the shipped one
    second = tmp_path / "second.yaml"
    second.write_text(yaml.safe_dump({**observing, "train": {**observing["train"], "init_from": str(shipped),
                                                             "warmup_steps": 10_000}}))
    summary = train_multiskill(multiskill_run_config(random_experts_dir, second, steps=80), tmp_path / "again",
                               progress_bar=False)
    assert summary["train/updates"] == 0
    a, b = load_npz(shipped / "gating.npz"), load_npz(tmp_path / "again" / "gating.npz")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    blind = tmp_path / "blind.yaml"    # a gating network that reads other inputs cannot start from it
    blind.write_text(yaml.safe_dump({**TINY, "train": {**TINY["train"], "init_from": str(shipped)}}))
    with pytest.raises(SkillswitchError, match="another shape"):
        train_multiskill(multiskill_run_config(random_experts_dir, blind, steps=80), tmp_path / "x", progress_bar=False)


def test_expert_exploration_acts_segments_with_one_experts_own_action(tmp_path, random_experts_dir):
    path = tmp_path / "explore.yaml"
    path.write_text(yaml.safe_dump({**TINY, "composite": {"gating_hidden": [32, 32], "expert_exploration": 0.5,
                                                          "exploration_segment_s": [0.2, 0.4]}}))
    trainee = MultiSkillTrainee(multiskill_run_config(random_experts_dir, path), tmp_path / "run")
    trainee.epoch_start(0)
    obs = trainee.task.reset()
    composite = np.full((2, 12), 5.0, np.float32)  # outside [-1, 1]: marks the composite's own actions
    acting = []
    for t in range(3000):
        actions = trainee.behaviour(obs, composite, 2 * t)
        acting.append(trainee.explore_expert.copy())
        for n, k in enumerate(trainee.explore_expert):
            if k < 0:
                assert (actions[n] == 5.0).all()
                continue
            expert = trainee.experts[EXPERTS[k]]
            mean, log_std = expert.gaussian(obs[n, list(trainee.expert_inputs[k])])
            z = (np.arctanh(np.clip(actions[n], -0.999999, 0.999999)) - mean) / np.exp(log_std)
            assert np.abs(z).max() < 6.0  # a sample of that expert's own Gaussian
    acting = np.array(acting)
    assert 0.4 < (acting >= 0).mean() < 0.6
    assert set(np.unique(acting[acting >= 0])) == set(range(len(EXPERTS)))
    for n in range(2):  # segments of 0.2-0.4 s are 5-10 steps of one expert
        edges = np.flatnonzero(np.diff(np.concatenate(([-1], acting[:, n], [-1]))))
        lengths = [b - a for a, b in zip(edges[:-1], edges[1:]) if acting[a, n] >= 0]
        assert min(lengths[:-1]) >= 5 and max(lengths) <= 30  # back-to-back segments of one expert join


def test_a_run_can_start_from_another_runs_gating(tmp_path, random_experts_dir):
    first = tmp_path / "first"
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    train_multiskill(multiskill_run_config(random_experts_dir, config, steps=80), first, progress_bar=False)
    # a learning rate of ~0 keeps what the second run starts from
    frozen = {**TINY, "train": {**TINY["train"], "init_from": str(first)}, "sac": {**TINY["sac"], "lr": 1e-12}}
    config.write_text(yaml.safe_dump(frozen))
    train_multiskill(multiskill_run_config(random_experts_dir, config, steps=80), tmp_path / "second", progress_bar=False)
    a, b = load_npz(first / "gating.npz"), load_npz(tmp_path / "second" / "gating.npz")
    for k in a:
        np.testing.assert_allclose(b[k], a[k], atol=1e-6)
    # a gating network that also observes the thresholds starts as the blind one: its new inputs weigh zero
    told = {**frozen, "goal": {**TINY["goal"], "observe_thresholds": True}}
    config.write_text(yaml.safe_dump(told))
    train_multiskill(multiskill_run_config(random_experts_dir, config, steps=80), tmp_path / "told", progress_bar=False)
    c = load_npz(tmp_path / "told" / "gating.npz")
    assert c["w0"].shape[0] == a["w0"].shape[0] + 2
    np.testing.assert_allclose(c["w0"][:-2], a["w0"], atol=1e-6)
    np.testing.assert_allclose(c["w0"][-2:], 0.0, atol=1e-6)
    blind, observing = load_multiskill(first), load_multiskill(tmp_path / "told")
    obs = np.random.default_rng(0).normal(size=(6, observing.gating_input[-1] + 1)).astype(np.float32)
    np.testing.assert_allclose(observing.gaussian(obs)[2], blind.gaussian(obs[:, :-2])[2], atol=1e-5)
    config.write_text(yaml.safe_dump({**TINY, "train": {**TINY["train"], "init_from": str(tmp_path / "tiny.yaml")}}))
    with pytest.raises(SkillswitchError, match="not from a run config"):
        train_multiskill(multiskill_run_config(random_experts_dir, config), tmp_path / "third", progress_bar=False)


def test_resume_refuses_changed_experts(tmp_path, random_experts_dir, tiny_config):
    run = tmp_path / "run"
    train_multiskill(multiskill_run_config(random_experts_dir, tiny_config, steps=80), run, progress_bar=False)
    weights = load_npz(random_experts_dir / "trot" / "policy.npz")
    weights["b0"] = weights["b0"] + 1.0
    np.savez(random_experts_dir / "trot" / "policy.npz", **weights)
    with pytest.raises(SkillswitchError, match="other experts"):
        train_multiskill(multiskill_run_config(random_experts_dir, tiny_config), run, resume=True, progress_bar=False)


@pytest.mark.parametrize("overrides, match", [
    ({"goal": {"x1": 3.0}}, "the starting thresholds are switch.x0"),
    ({"composite": {"weighting": "sum"}}, "CompositeConfig.weighting = 'sum' is out of range"),
    ({"gating": {}}, "unknown run config section"),
    ({"switch": {"population": 1}}, "SwitchSearchConfig.population = 1 is out of range"),
    ({"switch": {"schedule": "never"}}, "SwitchSearchConfig.schedule = 'never' is out of range"),
    ({"switch": {"stop_std": 0.0}}, "SwitchSearchConfig.stop_std = 0.0 is out of range"),
    ({"switch": {"schedule": "after_training", "train_uniform_fraction": 1.0}},
     "after_training searches the trained policy, fixed: it needs candidate_fitness: rollout"),
])
def test_bad_config_is_one_line_error(tmp_path, random_experts_dir, overrides, match):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(overrides))
    with pytest.raises(SkillswitchError, match=match) as err:
        multiskill_run_config(random_experts_dir, path)
    assert "\n" not in str(err.value)


# ray.init starts its processes with subprocess (fork + exec at once), which Python flags under JAX.
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_candidate_fitness_follows_its_thresholds_identically_in_a_worker_process(tmp_path, random_experts_dir, tiny_config):
    """A generation's candidates on the real fitness (branch, K relabelled updates, evaluate):
    thresholds that change the reference pattern change the fitness, the same thresholds
    give the same fitness, and a Ray worker computes exactly what the driver does."""
    trainee = MultiSkillTrainee(multiskill_run_config(random_experts_dir, tiny_config), tmp_path / "run")
    state = trainee.init_state(jax.random.PRNGKey(0))
    replay_task = trainee.task
    from skillswitch.learn.replay import ReplayBuffer

    replay = ReplayBuffer(10_000, replay_task.obs_dim, replay_task.act_dim, trainee.component_names, trainee.extra_names,
                          trainee.extra_shapes)
    obs = replay_task.reset()
    rng = np.random.default_rng(0)
    for _ in range(60):
        actions = rng.uniform(-1, 1, (2, 12)).astype(np.float32)
        step = one_step(trainee, actions)
        comps, extras, _ = trainee.record(step)
        replay.add_batch(obs, actions, step.reward, step.next_obs, step.terminated, reward_components=comps, **extras)
        obs = step.next_obs
    # distances in this buffer are 0-15 m: (0.1, 0.2) makes nearly everything gallop, (14, 14.9) trot
    candidates = [(0.1, 0.2), (14.0, 14.9), (0.1, 0.2)]
    batches = replay.sample(np.random.default_rng(1), 32, 4)
    # random experts rarely match any pattern; give each pattern a distinct match so the bands differ
    columns = [trainee.component_names.index(f"match_{p}") for p in ("trot", "bound", "gallop")]
    batches["reward_components"][..., columns] = np.array([1.0, 0.0, 0.5], np.float32)
    fitness = BranchAndTrainFitness(state, batches, trainee.component_names, trainee.config.goal)
    serial = [fitness(candidate(*x)) for x in candidates]
    assert serial[0] != serial[1] and serial[0] == serial[2]
    with make_executor("process", max_workers=1) as executor:
        remote = executor.map(score_candidate, [(candidate(*x),) for x in candidates], shared=fitness)
    assert remote == serial


def test_an_observing_gating_trains_on_each_episodes_own_thresholds(tmp_path, random_experts_dir):
    """With goal.observe_thresholds, episodes draw their thresholds from the search distribution,
    the replay keeps them, rewards are relabelled with them, and a candidate's batches and
    evaluation episodes observe the candidate's own."""
    config = tmp_path / "told.yaml"
    config.write_text(yaml.safe_dump({**TINY, "goal": {**TINY["goal"], "observe_thresholds": True}}))
    run_config = multiskill_run_config(random_experts_dir, config)
    trainee = MultiSkillTrainee(run_config, tmp_path / "run")
    assert trainee.extra_names == ("distance", "x1", "x2", "actor_inputs", "next_actor_inputs")
    obs = trainee.task.reset()
    told = trainee.task.robot_thresholds
    assert told.shape == (2, 2) and np.all(told[:, 0] < told[:, 1]) and not np.allclose(told, (2.0, 5.0))
    np.testing.assert_allclose(obs[:, -2:], told / 15.0, rtol=1e-6)
    step = one_step(trainee, np.zeros((2, 12), np.float32))
    comps, extras, _ = trainee.record(step)
    np.testing.assert_allclose(np.stack((extras["x1"], extras["x2"]), axis=1), told)
    # the experts' Gaussians the update takes from the replay are the experts' own on each observation
    for key, obs_key in (("actor_inputs", "obs"), ("next_actor_inputs", "next_obs")):
        means, log_stds = unpack_expert_gaussians(extras[key], len(EXPERTS))
        for k, name in enumerate(EXPERTS):
            mean, log_std = trainee.experts[name].gaussian(getattr(step, obs_key)[:, trainee.expert_inputs[k]])
            np.testing.assert_allclose(means[k], mean, rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(log_stds[k], log_std, rtol=1e-5, atol=1e-6)
    columns = np.stack([comps[name] for name in COMPONENTS], axis=-1)
    batch = {"reward_components": columns, "distance": extras["distance"], "x1": extras["x1"], "x2": extras["x2"]}
    np.testing.assert_allclose(trainee.prepare_batches(batch)["reward"],
                               relabel(comps, extras["distance"], told[:, 0], told[:, 1], run_config.goal), rtol=1e-6)
    state = trainee.init_state(jax.random.PRNGKey(0))
    seen = []

    def evaluate(branch, episodes, seed, thresholds):
        seen.append(thresholds)
        return 0.0

    rng = np.random.default_rng(0)
    batches = {"obs": rng.normal(size=(4, 32, trainee.task.obs_dim)).astype(np.float32),
               "next_obs": rng.normal(size=(4, 32, trainee.task.obs_dim)).astype(np.float32),
               "action": rng.uniform(-1, 1, (4, 32, 12)).astype(np.float32), "terminated": np.zeros((4, 32), np.float32),
               "reward": np.zeros((4, 32), np.float32), "distance": rng.uniform(0, 15, (4, 32)),
               "reward_components": np.zeros((4, 32, 7), np.float32)}
    probe = BranchAndTrainFitness(state, batches, COMPONENTS, run_config.goal, evaluate=evaluate)
    probe(candidate(3.0, 9.0, seed=3))
    assert seen == [(3.0, 9.0)]
    assert np.all(batches["obs"][..., -2:] != np.float32(0.2))   # the shared batches stay as they were
    # ... and the branch's see the candidate's: its fitness differs from one whose thresholds differ
    # only in what the observation holds (the reward components are all zero)
    fitness = BranchAndTrainFitness(state, batches, COMPONENTS, run_config.goal)
    assert fitness(candidate(3.0, 9.0, seed=3)) != fitness(candidate(0.5, 1.0, seed=3))


def test_a_fitness_on_the_whole_reward_counts_the_candidates_contact_pattern(tmp_path, random_experts_dir, tiny_config):
    """switch.fitness "r": even a blind gating network's episodes score differently under other
    thresholds, because r's contact term asks for their patterns; "r_g" does not see them."""
    trainee = MultiSkillTrainee(multiskill_run_config(random_experts_dir, tiny_config), tmp_path / "run")
    state = trainee.init_state(jax.random.PRNGKey(0))
    goal = trainee.config.goal
    near, far = (goal_objectives(state, 2, 5, goal, x) for x in ((0.5, 1.0), (10.0, 14.0)))
    np.testing.assert_array_equal(near["r_g"], far["r_g"])
    assert (near["r"] != far["r"]).any() and (near["r"] != near["r_g"]).any()


def test_the_rollout_fitness_scores_the_policy_told_each_candidates_thresholds(tmp_path, random_experts_dir):
    """switch.candidate_fitness rollout: no training, the candidate's thresholds reach the observing gating
    network, the same candidate scores the same, and a blind gating network is refused."""
    config = tmp_path / "told.yaml"
    config.write_text(yaml.safe_dump({**TINY, "goal": {**TINY["goal"], "observe_thresholds": True},
                                      "switch": {**TINY["switch"], "candidate_fitness": "rollout", "fitness": "energy"}}))
    run_config = multiskill_run_config(random_experts_dir, config)
    trainee = MultiSkillTrainee(run_config, tmp_path / "run")
    state = trainee.init_state(jax.random.PRNGKey(0))
    fitness = RolloutFitness(state, run_config.goal, "energy")
    near, far = fitness(candidate(0.5, 1.0, seed=3, episodes=2)), fitness(candidate(10.0, 14.0, seed=3, episodes=2))
    assert near != far and near == fitness(candidate(0.5, 1.0, seed=3, episodes=2))
    told = goal_objectives(state, 2, 3, run_config.goal, (0.5, 1.0))["energy"]
    assert near == pytest.approx(told.mean())    # energy: lower is better, the cost is its mean
    assert RolloutFitness(state, run_config.goal, "r_g")(candidate(0.5, 1.0, seed=3, episodes=2)) == pytest.approx(
        -goal_objectives(state, 2, 3, run_config.goal, (0.5, 1.0))["r_g"].mean())
    with pytest.raises(SkillswitchError, match="observes its switch distances"):
        RolloutFitness(state, goal_config(), "r_g")
    with pytest.raises(SkillswitchError, match="unknown objective 'speed'"):
        RolloutFitness(state, run_config.goal, "speed")
    blind = tmp_path / "blind.yaml"
    blind.write_text(yaml.safe_dump({**TINY, "switch": {**TINY["switch"], "candidate_fitness": "rollout"}}))
    with pytest.raises(SkillswitchError, match="needs goal.observe_thresholds"):
        multiskill_run_config(random_experts_dir, blind)
    # a training run with it: CMA-ES generations record their own best and mean, the export its objective
    train_multiskill(run_config, tmp_path / "trained", progress_bar=False)
    history = json.loads((tmp_path / "trained" / "cma_history.json").read_text())["generations"]
    for g in history:
        costs = [c[2] for c in g["candidates"]]
        assert g["generation_best_cost"] == min(costs) and g["generation_mean_cost"] == pytest.approx(np.mean(costs))
    meta = load_multiskill(tmp_path / "trained").metadata
    assert meta["objective"] == "energy" and meta["candidate_fitness"] == "rollout"


def test_a_far_goal_off_the_heading_asks_for_the_bound_in_training_and_in_candidates(tmp_path, random_experts_dir):
    """goal.gallop_heading_deg: the trainee's batches and a candidate's are relabelled with each
    transition's goal bearing, which the next observation holds."""
    from skillswitch.tasks.goal import GOAL_OBS

    config = tmp_path / "turn.yaml"
    config.write_text(yaml.safe_dump({**TINY, "goal": {**TINY["goal"], "gallop_heading_deg": 90.0}}))
    trainee = MultiSkillTrainee(multiskill_run_config(random_experts_dir, config), tmp_path / "run")
    assert trainee.config.goal.needs_bearing
    rng = np.random.default_rng(0)
    next_obs = rng.normal(size=(4, 32, trainee.task.obs_dim)).astype(np.float32)
    next_obs[:, :16, GOAL_OBS] = (0.6, 0.0)     # 9 m ahead
    next_obs[:, 16:, GOAL_OBS] = (-0.6, 0.1)    # 9 m behind
    comps = np.zeros((4, 32, 7), np.float32)
    comps[..., COMPONENTS.index("match_bound")] = 1.0   # the feet bound
    batches = {"obs": rng.normal(size=(4, 32, trainee.task.obs_dim)).astype(np.float32), "next_obs": next_obs,
               "action": rng.uniform(-1, 1, (4, 32, 12)).astype(np.float32), "terminated": np.zeros((4, 32), np.float32),
               "reward": np.zeros((4, 32), np.float32), "distance": np.full((4, 32), 9.0), "reward_components": comps}
    reward = trainee.prepare_batches(batches)["reward"]
    np.testing.assert_allclose(reward[:, :16], 0.0)      # far ahead: the gallop's pattern, which they miss
    np.testing.assert_allclose(reward[:, 16:], 0.2)      # far behind: the bound's
    state = trainee.init_state(jax.random.PRNGKey(0))
    probe = jnp.asarray(next_obs[0, :4])

    def evaluate(branch, episodes, seed, thresholds):
        return float(jnp.sum(sac.act(branch, probe, None, deterministic=True)))

    told = BranchAndTrainFitness(state, batches, COMPONENTS, trainee.config.goal, evaluate=evaluate)
    paper = BranchAndTrainFitness(state, batches, COMPONENTS, goal_config(), evaluate=evaluate)
    assert told(candidate(2.0, 5.0, seed=3)) != paper(candidate(2.0, 5.0, seed=3))


def candidate(x1, x2, seed=7, updates=4, episodes=1):
    return Candidate(x1, x2, seed=seed, generation=0, index=0, updates=updates, eval_episodes=episodes)


def test_cli_trains_and_names_a_missing_expert(tmp_path, random_experts_dir, tiny_config, capsys):
    from skillswitch.cli import main

    run = tmp_path / "run"
    assert main(["train-multiskill", "--experts", str(random_experts_dir), "--config", str(tiny_config),
                 "--out", str(run), "--steps", "80", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["out"] == str(run) and (run / "gating.npz").is_file()
    (random_experts_dir / "bound" / "policy.json").unlink()
    assert main(["train-multiskill", "--experts", str(random_experts_dir), "--out", str(tmp_path / "other")]) == 2
    err = capsys.readouterr().err.strip()
    assert "bound" in err and "policy.json" in err and "\n" not in err


def test_experts_that_observe_their_previous_action_get_the_composites(tmp_path, wiring_config):
    from conftest import write_random_experts

    from skillswitch.policies.composite import expert_inputs
    from skillswitch.policies.gaussian import numpy_actor_forward
    TURN_OBS = 31   # after the state (21), the goal (2) and four clocks (8)

    experts = write_random_experts(tmp_path / "experts", turning=("trot",), previous_action=("pace", "trot"))
    config = multiskill_run_config(experts, wiring_config)
    assert config.goal.previous_action_experts == ("trot", "pace")
    trainee = MultiSkillTrainee(config, tmp_path / "run")
    obs = trainee.task.reset()
    previous = trainee.task.layout.slice("previous_action")
    assert obs.shape == (2, 44) and previous == slice(32, 44)
    np.testing.assert_array_equal(obs[:, previous], 0.0)
    action = np.linspace(-0.6, 0.6, 24, dtype=np.float32).reshape(2, 12)
    obs = trainee.task.step(action)[0]
    np.testing.assert_allclose(obs[:, previous], action)
    inputs = dict(zip(EXPERTS, expert_inputs(**{k: getattr(config.goal, k) for k in ("turning_experts", "previous_action_experts")})))
    assert inputs["trot"][-13:] == (TURN_OBS, *range(32, 44)) and inputs["pace"][-12:] == tuple(range(32, 44))
    assert len(inputs["bound"]) == 23 and len(inputs["recovery"]) == 21
    run = tmp_path / "run"
    train_multiskill(multiskill_run_config(experts, wiring_config, steps=80), run, progress_bar=False)
    policy = load_multiskill(run)
    policy.gating["b2"] = np.array([-50.0, -50.0, 50.0, -50.0, -50.0], np.float32)  # all weight on pace
    mean, _, _ = policy.gaussian(obs)
    want_mean, _ = numpy_actor_forward(policy.experts["pace"].weights, obs[:, list(inputs["pace"])])
    np.testing.assert_allclose(mean, want_mean, atol=1e-4)


def test_experts_that_observe_their_pattern_get_it_at_their_own_clock(tmp_path, wiring_config):
    from conftest import write_random_experts

    from skillswitch.gaits import phase_features
    from skillswitch.policies.composite import expert_inputs

    experts = write_random_experts(tmp_path / "experts", turning=("gallop",), desired_contact=("bound", "gallop"))
    config = multiskill_run_config(experts, wiring_config)
    assert config.goal.desired_contact_experts == ("bound", "gallop")
    task = MultiSkillTrainee(config, tmp_path / "run").task
    inputs = dict(zip(EXPERTS, expert_inputs(**config.goal.expert_features)))
    assert [len(inputs[n]) for n in EXPERTS] == [21, 23, 23, 27, 28]   # + clock, feet down, turn command
    obs, seen = task.reset(), []
    for _ in range(10):
        for name in ("bound", "gallop"):   # the expert's own observation, as its single-skill task lays it out
            own = obs[:, list(inputs[name])]
            np.testing.assert_allclose(own[:, 21:23], phase_features(task.clocks[name].phase), atol=1e-6)
            np.testing.assert_array_equal(own[:, 23:27], task.patterns[name].desired_contact(task.clocks[name].phase))
            seen.append(own[:, 23:27])
        obs = task.step(np.zeros((2, 12), np.float32))[0]
    assert 0.2 < np.mean(seen) < 0.6


def test_turning_experts_get_the_goal_bearing_as_their_turn_command(tmp_path, wiring_config):
    from conftest import write_random_experts

    from skillswitch.policies.composite import expert_inputs
    from skillswitch.policies.gaussian import numpy_actor_forward
    from skillswitch.tasks.goal import GOAL_OBS

    TURN_OBS = 31

    experts = write_random_experts(tmp_path / "experts", turning=("trot", "bound", "gallop"))
    config = multiskill_run_config(experts, wiring_config)
    assert config.goal.turning_experts == ("trot", "bound", "gallop")
    trainee = MultiSkillTrainee(config, tmp_path / "run")
    obs = trainee.task.reset()
    assert obs.shape == (2, 32)
    bearing = np.arctan2(obs[:, GOAL_OBS.start + 1], obs[:, GOAL_OBS.start])
    assert config.goal.turn_gain == 4.0
    np.testing.assert_allclose(obs[:, TURN_OBS], np.clip(4.0 * bearing, -1.0, 1.0), atol=1e-6)
    inputs = dict(zip(EXPERTS, expert_inputs(config.goal.turning_experts)))
    assert inputs["trot"][-1] == TURN_OBS and TURN_OBS not in inputs["pace"] and TURN_OBS not in inputs["recovery"]
    run = tmp_path / "run"
    train_multiskill(multiskill_run_config(experts, wiring_config, steps=80), run, progress_bar=False)
    policy = load_multiskill(run)
    # the composite with all weight on trot is trot's own Gaussian on trot's slice, command included
    policy.gating["b2"] = np.array([-50.0, 50.0, -50.0, -50.0, -50.0], np.float32)
    mean, log_std, _ = policy.gaussian(obs)
    want_mean, want_log_std = numpy_actor_forward(policy.experts["trot"].weights, obs[:, list(inputs["trot"])])
    np.testing.assert_allclose(mean, want_mean, atol=1e-4)
    np.testing.assert_allclose(log_std, want_log_std, atol=1e-4)


def test_a_search_after_training_runs_on_the_trained_policy_fixed_and_ships_its_converged_thresholds(
        tmp_path, random_experts_dir):
    """switch.schedule after_training: no generation during training (every episode's thresholds
    uniform over the feasible pairs), then CMA-ES on the trained composite with one episode set
    for the whole search, until both stds fall below stop_std; multiskill.json gets the search's
    thresholds; a second --resume changes nothing."""
    settings = {**TINY, "goal": {**TINY["goal"], "observe_thresholds": True},
                "switch": {**TINY["switch"], "candidate_fitness": "rollout", "fitness": "energy",
                           "schedule": "after_training", "train_uniform_fraction": 1.0, "fixed_episodes": True,
                           "generations": 40, "stop_std": 0.3, "sigma0": 0.5, "min_gap": 0.5,
                           # random experts' energy slopes to the far bound of [0.5, 12]: a box the search
                           # can settle in within the budget, with cma 4.4-4.6 alike
                           "search_bounds": [0.5, 6.0]}}
    config = tmp_path / "after.yaml"
    config.write_text(yaml.safe_dump(settings))
    run = tmp_path / "run"
    train_multiskill(multiskill_run_config(random_experts_dir, config), run, progress_bar=False)
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and not any("switch/generation" in r for r in rows)
    history = json.loads((run / "cma_history.json").read_text())["generations"]
    assert 1 < len(history) < 40 and max(history[-1]["stds"]) < 0.3 <= max(history[-2]["stds"])
    assert len({g["seed"] for g in history}) == 1          # one episode set for the whole search
    meta = load_multiskill(run).metadata
    assert (meta["x1"], meta["x2"]) == (history[-1]["x1"], history[-1]["x2"]) != (2.0, 5.0)
    assert meta["cma_generations"] == len(history) and meta["cma_converged"] is True
    # every candidate scored on the fixed episodes: the same thresholds score the same in any generation
    scored = {}
    for g in history:
        for x1, x2, cost in g["candidates"]:
            assert scored.setdefault((x1, x2), cost) == cost
    before = (run / "cma_history.json").read_text()
    train_multiskill(multiskill_run_config(random_experts_dir, config), run, resume=True, progress_bar=False)
    assert (run / "cma_history.json").read_text() == before
    # trained further, the policy changes: the search starts again on it, not from the stale history
    train_multiskill(multiskill_run_config(random_experts_dir, config, steps=240), run, resume=True,
                     progress_bar=False)
    again = json.loads((run / "cma_history.json").read_text())["generations"]
    assert [c[:2] for c in again[0]["candidates"]] == [c[:2] for c in history[0]["candidates"]]   # same draws
    assert [c[2] for c in again[0]["candidates"]] != [c[2] for c in history[0]["candidates"]]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**settings, "switch": {**settings["switch"], "train_uniform_fraction": 0.5}}))
    with pytest.raises(SkillswitchError, match="after_training searches the trained policy"):
        multiskill_run_config(random_experts_dir, bad)


def test_the_shipped_composite_recipe_loads_with_the_shipped_experts():
    """configs/multiskill.yaml as `train-multiskill --experts policies` reads it: every key known, the
    search after training on a rollout fitness of an objective that no candidate's own contact
    pattern defines."""
    from pathlib import Path

    from skillswitch.tasks.objectives import OBJECTIVES

    root = Path(__file__).resolve().parents[1]
    config = multiskill_run_config(str(root / "policies"), recipe("multiskill"))
    assert config.goal.observe_thresholds and config.switch.schedule == "after_training"
    assert config.switch.candidate_fitness == "rollout" and config.switch.fixed_episodes
    assert config.switch.fitness in OBJECTIVES and config.switch.fitness != "r"
    assert 90.0 <= config.goal.gallop_heading_deg < 180.0
    assert config.switch.min_gap >= 2.0 and config.switch.bounds[0] >= 0.5


def test_the_speed_command_recipe_turns_round_on_the_trot_it_commands(tmp_path):
    """configs/multiskill-command.yaml over experts whose trot takes a speed command: the trot's
    turn and speed commands reach it, and every band asks for the trot with the goal behind."""
    from conftest import write_random_experts

    from skillswitch.policies.composite import expert_inputs
    from skillswitch.tasks.goal import GoalTask

    experts = write_random_experts(tmp_path / "experts", turning=("pace", "bound", "gallop"), speed_commanded=("trot",))
    config = multiskill_run_config(str(experts), recipe("multiskill-command"))
    goal = config.goal
    assert goal.speed_commanded_experts == ("trot",) and goal.turning_experts == ("trot", "pace", "bound", "gallop")
    assert goal.turn_heading_deg == 90.0 and goal.needs_bearing and goal.speed_turn_rate_max == 2.0
    layout = GoalTask(goal, num=1).layout
    trot = expert_inputs(**goal.expert_features)[1]
    assert trot[-2:] == (layout.slice("speed_turn_command").start, layout.slice("speed_command").start)
