"""CMA-ES switch-criteria discovery: convergence, the x1 < x2 constraint, the branch-and-train
fitness, executors (serial / process / ray give the same values), resume, config errors, figure."""
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from skillswitch.errors import SkillswitchError
from skillswitch.learn import sac
from skillswitch.learn.replay import ReplayBuffer
from skillswitch.learn.executors import EXECUTORS, make_executor
from skillswitch.learn.fitness import BranchAndTrainFitness, Candidate, SyntheticBowlFitness
from skillswitch.learn.switch_config import switch_search_config
from skillswitch.learn.switching import RECORD_KEYS, SwitchSearch, repair
from skillswitch.tasks.goal import COMPONENTS, goal_config


def run(search, generations, fitness=SyntheticBowlFitness(), executor=None):
    return [search.step(fitness, executor) for _ in range(generations)]


def assert_feasible(records, min_gap=0.05, bounds=(0.0, 15.0)):
    for r in records:
        assert bounds[0] <= r["x1"] < r["x2"] <= bounds[1]
        assert r["x2"] - r["x1"] >= min_gap - 1e-12
        for x1, x2, _ in r["candidates"]:
            assert bounds[0] <= x1 < x2 <= bounds[1] and x2 - x1 >= min_gap - 1e-12


# ---------------------------------------------------------------------- CMA-ES on known optima
def test_converges_to_the_bowl_minimum_and_writes_the_history(tmp_path):
    path = tmp_path / "cma_history.json"
    search = SwitchSearch(switch_search_config(seed=0), history_path=path)  # paper settings: population 50
    assert search.thresholds == (2.0, 5.0)
    records = run(search, 12, SyntheticBowlFitness(optimum=(2.2, 4.3)))
    assert_feasible(records)
    errors = [math.hypot(r["x1"] - 2.2, r["x2"] - 4.3) for r in records]
    assert errors[-1] < 1e-3, errors
    assert min(g for g, e in enumerate(errors, 1) if e < 0.05) <= 6  # measured: 2-3 generations
    costs = [r["best_cost"] for r in records]
    assert all(b <= a for a, b in zip(costs, costs[1:])) and costs[-1] < 1e-4
    assert search.thresholds == (records[-1]["x1"], records[-1]["x2"])
    data = json.loads(path.read_text())
    assert list(data) == ["generations"] and len(data["generations"]) == 12
    for g, r in enumerate(data["generations"], 1):
        assert set(RECORD_KEYS) <= set(r) and r["generation"] == g
        assert len(r["candidates"]) == 50 and all(len(c) == 3 for c in r["candidates"])
        assert min(c[2] for c in r["candidates"]) == r["generation_best_cost"] >= r["best_cost"]
        assert len(r["mean"]) == 2 and r["sigma"] > 0 and len(r["best_x"]) == 2
    assert data["generations"] == search.history


def test_an_optimum_beyond_x1_equal_x2_is_approached_on_the_narrowest_band():
    # The bowl's minimum (6, 3) has x1 > x2: the best feasible thresholds are the narrowest
    # bound band at the point of the diagonal nearest to it, (4.5 -+ min_gap / 2).
    config = switch_search_config(seed=1, population=20)
    records = run(SwitchSearch(config), 25, SyntheticBowlFitness(optimum=(6.0, 3.0)))
    assert_feasible(records, config.min_gap)
    assert abs(records[-1]["x1"] - 4.475) < 0.05 and abs(records[-1]["x2"] - 4.525) < 0.05
    costs = [r["best_cost"] for r in records]
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    assert costs[-1] == pytest.approx(2 * 1.525**2, abs=0.05)


def test_a_wide_minimum_band_is_a_bound_the_search_converges_onto():
    # optimum (1, 1.5) inside a 2 m minimum band: the best feasible thresholds are the 2 m band
    # nearest to it, (0.25, 2.25); the search's standard deviations shrink there (no flat strip)
    config = switch_search_config(seed=4, population=8, min_gap=2.0)
    records = run(SwitchSearch(config), 40, SyntheticBowlFitness(optimum=(1.0, 1.5)))
    assert_feasible(records, 2.0)
    assert abs(records[-1]["x1"] - 0.25) < 0.05 and abs(records[-1]["x2"] - 2.25) < 0.05
    assert max(records[-1]["stds"]) < 0.05


def test_an_optimum_in_a_corner_of_the_bounds_converges_in_the_thresholds():
    # the widest bands the bounds allow, x1 = hi - min_gap and x2 = hi: every draw beyond the
    # corner repairs to it, so the CMA-ES distribution widens there (sigma grows), but the
    # thresholds it stands for, which `stds` and `converged` measure, are all the corner's
    config = switch_search_config(seed=5, population=6, sigma0=1.0, bounds=(0.5, 12.0), min_gap=2.0, stop_std=0.15)
    search = SwitchSearch(config)
    fitness = lambda x: -(x[0] + x[1])   # lower cost for later switches: the corner (10, 12)
    records = []
    while not search.converged() and len(records) < 30:
        records.append(search.tell([fitness(x) for x in search.ask()]))
    assert_feasible(records, 2.0, (0.5, 12.0))
    assert search.converged() and len(records) < 30, [r["stds"] for r in records]
    assert abs(records[-1]["x1"] - 10.0) < 0.05 and records[-1]["x2"] == 12.0
    # the distribution's own spread is no measure there: it is wider than the repaired draws'
    genotype = np.sqrt(np.diag(search.threshold_distribution()[1]))
    assert max(genotype) > 10 * max(records[-1]["stds"])


def test_search_bounds_keep_the_search_in_its_box_and_training_over_the_bounds():
    # later switches cost less: the corner of the search's box (8, 10), not of the bounds (10, 12);
    # training episodes drawn uniformly still cover every feasible pair of the bounds
    config = switch_search_config(seed=5, population=6, sigma0=1.0, bounds=(0.5, 12.0), search_bounds=(0.5, 10.0),
                                  min_gap=2.0, stop_std=0.15, train_uniform_fraction=1.0)
    search = SwitchSearch(config)
    records = []
    while not search.converged() and len(records) < 30:
        records.append(search.tell([-(x[0] + x[1]) for x in search.ask()]))
    assert_feasible(records, 2.0, (0.5, 10.0))
    assert search.converged() and abs(records[-1]["x1"] - 8.0) < 0.05 and records[-1]["x2"] == 10.0
    drawn = search.sample_thresholds(np.random.default_rng(0), 4000)
    assert drawn[:, 1].max() > 11.5 and (drawn[:, 1] <= 12.0).all() and (drawn[:, 1] - drawn[:, 0] >= 2.0 - 1e-9).all()


def test_thresholds_from_best_follow_the_best_candidate():
    search = SwitchSearch(switch_search_config(seed=2, population=10, thresholds_from="best"))
    for r in run(search, 4, SyntheticBowlFitness(noise=0.3)):
        assert [r["x1"], r["x2"]] == r["best_x"]


def test_repair_maps_the_band_width_into_the_bounds():
    b = (0.0, 15.0)
    assert repair((3.0, 3.0), b, 0.05) == (3.0, 6.0)                        # (x1, w) -> (x1, x1 + w)
    assert repair((5.0, 0.0), b, 0.1) == pytest.approx((5.0, 5.1))          # w raised to min_gap
    assert repair((15.0, 1.0), b, 0.1) == pytest.approx((14.9, 15.0))       # x2 clipped, x1 keeps the gap
    assert repair((10.0, 8.0), b, 0.1) == pytest.approx((10.0, 15.0))
    assert repair((-1.0, 20.0), b, 0.1) == (0.0, 15.0)


def test_non_finite_fitness_counts_as_the_worst():
    def fitness(candidate):
        return math.nan if candidate.index % 2 else SyntheticBowlFitness()(candidate)

    search = SwitchSearch(switch_search_config(seed=3, population=8))
    r = run(search, 2, fitness)[-1]
    assert [c[2] is None for c in r["candidates"]] == [i % 2 == 1 for i in range(8)]
    assert math.isfinite(r["best_cost"])
    json.loads(json.dumps(search.history, allow_nan=False))


# ---------------------------------------------------------------------- branch-and-train fitness
OBS, ACT, B, K = 31, 12, 32, 20
TINY = sac.SACConfig(hidden=(16, 16), batch_size=B)
PROBE = np.random.default_rng(9).normal(size=(8, OBS)).astype(np.float32)
PAPER = goal_config()


def tiny_replay(n=512, seed=0):
    """Rewards that hang on the thresholds: match_trot = +5, match_bound = -5, match_gallop = 0,
    r_g = r_e = 0; goal distances spread over [0, 15] m but none in [2.0, 2.5)."""
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(n, OBS, ACT, component_names=COMPONENTS, extra_names=("distance",))
    distance = rng.uniform(0, 15, n)
    distance[(distance >= 2.0) & (distance < 2.5)] += 0.5
    components = {name: np.full(n, {"match_trot": 5.0, "match_bound": -5.0}.get(name, 0.0)) for name in COMPONENTS}
    replay.add_batch(obs=rng.normal(size=(n, OBS)), action=rng.uniform(-1, 1, (n, ACT)),
                     reward=np.zeros(n), next_obs=rng.normal(size=(n, OBS)), terminated=np.zeros(n),
                     reward_components=components, distance=distance)
    return replay


def leaves(tree):
    return [np.array(x) for x in jax.tree.leaves(tree)]


def probe_evaluate(branch, episodes, seed, thresholds=None):
    """Stand-in for E goal-task episodes: a deterministic function of the branched policy."""
    return 1000.0 * float(jnp.sum(sac.act(branch, PROBE, None, deterministic=True)))


def test_branch_and_train_fitness_trains_a_branch_on_the_candidates_relabelled_reward():
    state = sac.init(jax.random.PRNGKey(0), OBS, ACT, TINY)
    before = leaves(state)
    seen = []

    def evaluate(branch, episodes, seed, thresholds=None):
        seen.append((leaves(branch.critic_params), episodes, seed))
        return probe_evaluate(branch, episodes, seed)

    replay = tiny_replay()
    search = SwitchSearch(switch_search_config(population=4, candidate_updates=K, eval_episodes=3))
    seed = search.generation_seed()
    batches = replay.sample(np.random.default_rng(seed), B, K)
    fitness = BranchAndTrainFitness(state, batches, COMPONENTS, PAPER, evaluate=evaluate)
    candidates = [(1.0, 2.0), (10.0, 14.0), (2.1, 8.0), (2.4, 8.0)]
    values = search.evaluate(fitness, candidates)

    # Other thresholds, other reward, other learner, other fitness ...
    assert values[0] != values[1]
    assert any(not np.array_equal(a, b) for a, b in zip(seen[0][0], seen[1][0]))
    # ... and nothing else differs: thresholds that band every stored distance alike
    # (no distance lies in [2.0, 2.5)) train the identical learner.
    assert values[2] == values[3] != values[0]
    assert all(np.array_equal(a, b) for a, b in zip(seen[2][0], seen[3][0]))
    assert {(e, s) for _, e, s in seen} == {(3, search.generation_seed())}  # common random numbers

    # The branch is exactly K SAC updates on the relabelled batches.
    from skillswitch.learn.replay import named_components
    from skillswitch.tasks.goal import relabel
    batches = {**batches, "reward": relabel(named_components(batches["reward_components"], COMPONENTS),
                                            batches["distance"], 10.0, 14.0, PAPER).astype(np.float32)}
    reference = sac.copy_state(state)
    reference, _ = sac.update_many(reference.replace(key=jax.random.fold_in(reference.key, seed % 2**31)), batches)
    assert all(np.array_equal(a, b) for a, b in zip(leaves(reference.critic_params), seen[1][0]))
    assert values[1] == -1000.0 * float(jnp.sum(sac.act(reference, PROBE, None, deterministic=True)))

    # The shared learner is untouched and still usable (branches are copies, not donated).
    assert all(np.array_equal(a, b) for a, b in zip(before, leaves(state)))
    sac.act(state, PROBE, None, deterministic=True).block_until_ready()


def test_branch_and_train_fitness_names_what_its_batches_lack():
    state = sac.init(jax.random.PRNGKey(1), OBS, ACT, TINY)
    drawn = tiny_replay(seed=1).sample(np.random.default_rng(7), B, K)
    with pytest.raises(SkillswitchError, match="distance"):
        BranchAndTrainFitness(state, {k: v for k, v in drawn.items() if k != "distance"}, COMPONENTS, PAPER)
    with pytest.raises(SkillswitchError, match="'fell'"):
        BranchAndTrainFitness(state, drawn, COMPONENTS[:-1], PAPER)
    fitness = BranchAndTrainFitness(state, drawn, COMPONENTS, PAPER, evaluate=probe_evaluate)
    with pytest.raises(SkillswitchError, match="20 batches for K=5"):
        fitness(Candidate(1.0, 2.0, seed=7, generation=0, index=0, updates=5, eval_episodes=1))


# ---------------------------------------------------------------------- executors
# ray.init starts its processes with subprocess (fork + exec at once), which Python flags under JAX.
@pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning")
def test_serial_process_and_ray_give_identical_fitness():
    import ray  # a dev dependency: this test must run (and pass) wherever the dev extra is installed

    # Own seeds per candidate (no common random numbers), so the values differ by seed too.
    search = SwitchSearch(switch_search_config(seed=4, population=8, common_random_numbers=False))
    candidates = search.ask()
    results = {}
    for kind, options in (("serial", {}), ("process", {"max_workers": 2}), ("ray", {"num_cpus": 2})):
        with make_executor(kind, **options) as executor:
            results[kind] = search.evaluate(SyntheticBowlFitness(noise=1.0), candidates, executor)
            # on_result sees each value with its place, in this process, as its call ends
            seen = {}
            assert executor.map(pow, [(2, 3), (3, 2)], on_result=seen.__setitem__) == [8, 9] and seen == {0: 8, 1: 9}
    assert not ray.is_initialized()  # the executor shut down the Ray it started
    assert results["serial"] == results["process"] == results["ray"]
    assert len(set(results["serial"])) == len(candidates)
    with make_executor("process", max_workers=1) as executor:
        assert executor.map(pow, [(2, 3), (3, 2)]) == [8, 9]   # plain map without a shared object, too


def test_branch_and_train_fitness_is_the_same_in_a_worker_process():
    # The learner, the replay buffer and the evaluation travel to a spawned process.
    state = sac.init(jax.random.PRNGKey(2), OBS, ACT, TINY)
    batches = tiny_replay(seed=2).sample(np.random.default_rng(2), B, K)
    fitness = BranchAndTrainFitness(state, batches, COMPONENTS, PAPER, evaluate=probe_evaluate)
    search = SwitchSearch(switch_search_config(population=2, candidate_updates=K, common_random_numbers=False))
    candidates = [(1.0, 2.0), (10.0, 14.0)]
    serial = search.evaluate(fitness, candidates)
    with make_executor("process", max_workers=1) as executor:
        assert search.evaluate(fitness, candidates, executor) == serial


def test_make_executor_names_the_valid_kinds_and_options():
    with pytest.raises(SkillswitchError, match="serial, process, ray") as err:
        make_executor("mpi")
    assert "\n" not in str(err.value)
    with pytest.raises(SkillswitchError, match="max_workers"):
        make_executor("serial", max_workers=2)
    assert EXECUTORS == ("serial", "process", "ray")


# ---------------------------------------------------------------------- resume
def test_resume_from_a_checkpoint_or_the_history_file_continues_identically(tmp_path):
    config = switch_search_config(seed=5, population=10, common_random_numbers=False)
    noisy = SyntheticBowlFitness(noise=0.5)
    straight = run(SwitchSearch(config), 6, noisy)

    first = SwitchSearch(config, history_path=tmp_path / "a.json")
    run(first, 3, noisy)
    first.save(tmp_path / "search.npz")
    from_checkpoint = SwitchSearch.load(tmp_path / "search.npz", config)
    assert from_checkpoint.thresholds == first.thresholds and from_checkpoint.generation == 3
    run(from_checkpoint, 3, noisy)
    assert from_checkpoint.history == straight

    from_history = SwitchSearch.resume(config, tmp_path / "a.json")
    assert from_history.best_cost == first.best_cost and from_history.thresholds == first.thresholds
    run(from_history, 3, noisy)
    assert json.loads((tmp_path / "a.json").read_text())["generations"] == straight

    fresh = SwitchSearch.resume(config, tmp_path / "missing.json")
    assert fresh.generation == 0
    other = switch_search_config(seed=6, population=10, common_random_numbers=False)
    with pytest.raises(SkillswitchError, match="does not replay"):
        SwitchSearch.resume(other, tmp_path / "a.json")
    with pytest.raises(SkillswitchError, match="another config"):
        SwitchSearch.load(tmp_path / "search.npz", other)
    half = SwitchSearch(config)
    half.ask()
    with pytest.raises(SkillswitchError, match="half done"):
        half.state_dict()


# ---------------------------------------------------------------------- config and figure
@pytest.mark.parametrize("overrides, match", [
    ({"popsize": 10}, r"unknown SwitchSearchConfig key\(s\) 'popsize'; valid keys: population, "),
    ({"population": 1}, "population"),
    ({"sigma0": 0.0}, "sigma0"),
    ({"x0": (5.0, 2.0)}, "x0"),
    ({"x0": (2.0, 16.0)}, "x0"),
    ({"x0": (2.0,)}, "x0"),
    ({"bounds": (15.0, 0.0)}, "bounds"),
    ({"min_gap": 20.0}, "min_gap"),
    ({"search_bounds": (0.0, 16.0)}, "search_bounds"),
    ({"search_bounds": (5.0, 5.5), "min_gap": 1.0}, "search_bounds"),
    ({"search_bounds": (1.0, 4.0)}, "x0"),
    ({"candidate_updates": 0}, "candidate_updates"),
    ({"eval_episodes": 1.5}, "eval_episodes"),
    ({"thresholds_from": "median"}, "thresholds_from"),
    ({"executor": "mpi"}, "executor"),
    ({"seed": -1}, "seed"),
])
def test_bad_config_is_one_line_error(overrides, match):
    with pytest.raises(SkillswitchError, match=match) as err:
        switch_search_config(**overrides)
    assert "\n" not in str(err.value)


def test_config_defaults_are_the_papers():
    c = switch_search_config()
    assert (c.population, c.sigma0, c.x0, c.bounds, c.rl_iterations_per_generation) == (50, 1.0, (2.0, 5.0), (0.0, 15.0), 20)
    assert switch_search_config(x0=[1, 3]).x0 == (1, 3)  # YAML lists become tuples
    search = SwitchSearch(c)
    assert [i for i in range(1, 61) if search.due(i)] == [20, 40, 60]
    assert switch_search_config(executor="process", workers=3).executor_options() == {"max_workers": 3}


def test_warmup_delays_the_first_generation():
    search = SwitchSearch(switch_search_config(warmup_iterations=30, rl_iterations_per_generation=10))
    assert [i for i in range(1, 61) if search.due(i)] == [40, 50, 60]


def test_training_thresholds_keep_their_floor_spread_as_the_search_narrows():
    # a narrow search (sigma 0.05 m): without a floor the episodes' thresholds all but coincide
    narrow = dict(population=6, sigma0=0.05, x0=(2.0, 6.0))
    rng = np.random.default_rng(0)
    plain = SwitchSearch(switch_search_config(**narrow)).sample_thresholds(rng, 4000)
    floored = SwitchSearch(switch_search_config(**narrow, train_std_min=0.5)).sample_thresholds(rng, 4000)
    assert np.all(plain.std(axis=0) < 0.07)
    assert np.allclose(floored.std(axis=0), 0.5, atol=0.04)
    assert np.allclose(floored.mean(axis=0), (2.0, 6.0), atol=0.04)
    # a fraction drawn over every feasible pair: uniform over the triangle x2 - x1 >= 2 of [0, 15]^2
    mixed = SwitchSearch(switch_search_config(**narrow, min_gap=2.0, train_uniform_fraction=0.5)).sample_thresholds(
        rng, 8000)
    near_search = np.hypot(mixed[:, 0] - 2.0, mixed[:, 1] - 6.0) < 0.3
    assert abs(near_search.mean() - 0.5) < 0.03
    spread = mixed[~near_search]
    assert np.all(spread[:, 1] - spread[:, 0] >= 2.0 - 1e-9) and spread.min() >= 0.0 and spread.max() <= 15.0
    assert abs(np.mean(spread[:, 0]) - 13 / 3) < 0.2 and abs(np.mean(spread[:, 1]) - (26 / 3 + 2)) < 0.2
    # a search wider than the floor is left as it is
    wide = SwitchSearch(switch_search_config(population=6, sigma0=1.0, train_std_min=0.5)).sample_thresholds(rng, 4000)
    assert np.all(wide.std(axis=0) > 0.8)


def test_plot_history_draws_the_three_panels(tmp_path):
    from skillswitch.evaluate.figures import plot_history

    path = tmp_path / "cma_history.json"
    run(SwitchSearch(switch_search_config(population=10), history_path=path), 3)
    png = plot_history(path, tmp_path / "cma.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    plot_history(json.loads(path.read_text()), tmp_path / "again.png")
    with pytest.raises(SkillswitchError, match="cannot read"):
        plot_history(tmp_path / "missing.json", tmp_path / "x.png")
