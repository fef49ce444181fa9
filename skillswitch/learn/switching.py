"""Switch-criteria discovery: CMA-ES over the gait switch distances (x1, x2).

The reference contact pattern of the goal task is trot if d < x1, bound if
x1 <= d < x2 and gallop otherwise (d: distance to the goal). `SwitchSearch`
runs CMA-ES (the `cma` package, ask/tell) on (x1, w), the near band's edge and
the mid band's width w = x2 - x1, whose box bounds ([0, 15] m and
[min_gap, 15] m) pycma handles itself; x1 < x2 by construction:
one generation every `rl_iterations_per_generation` RL iterations of the
multi-skill training loop, which then trains with the generation's thresholds
(`search.thresholds`).

Candidate fitness is pluggable (`learn.fitness`): a callable object
`fitness(candidate) -> float`, lower is better, holding what the generation's
candidates share, called with each typed `learn.fitness.Candidate`.

Candidates are independent: each gets its thresholds and its seed from the
search (derived from `config.seed`, the generation and, without common random
numbers, its index), so the fitness values do not depend on the executor
(`learn.executors.make_executor("serial" | "process" | "ray")`) that runs them.

Outputs: `cma_history.json` (`{"generations": [record, ...]}`, rewritten
atomically after every generation; see `SwitchSearch.tell` for the record's
keys), resumable either from a checkpoint (`state_dict`, holding the pickled
CMA-ES object) or from the history file alone (`SwitchSearch.resume`, which
replays the recorded generations); `evaluate.figures.plot_history` draws the
paper's Fig. 4 from it (best cost, x1, x2 per generation).
"""
from __future__ import annotations

import json
import math
import os
import pickle
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from skillswitch import jsonio
from skillswitch.config import to_dict
from skillswitch.errors import SkillswitchError
from skillswitch.learn.executors import Executor, SerialExecutor
from skillswitch.learn.fitness import Candidate, Fitness
from skillswitch.learn.switch_config import SwitchSearchConfig
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic

HISTORY_FILE = "cma_history.json"
RECORD_KEYS = ("generation", "x1", "x2", "mean", "sigma", "stds", "best_x", "best_cost",
               "generation_best_cost", "generation_mean_cost", "seed", "candidates")
FIXED_EPISODES = 0x46_49_58   # the episode-set word of a search with fixed_episodes (no generation has it)


# ---------------------------------------------------------------------- repair
def to_search(thresholds: Sequence[float]) -> np.ndarray:
    """CMA-ES' coordinates (x1, w = x2 - x1) of thresholds (x1, x2)."""
    x1, x2 = (float(v) for v in thresholds)
    return np.array([x1, x2 - x1])


# (x1, x2) = THRESHOLDS_OF_SEARCH @ (x1, w): a linear map, so a Gaussian over (x1, w) is one over (x1, x2)
THRESHOLDS_OF_SEARCH = np.array([[1.0, 0.0], [1.0, 1.0]])
# `SwitchSearch.threshold_spread`: draws (a standard deviation to ~2%) and their fixed seed
SPREAD_DRAWS, SPREAD_SEED = 4000, 0x5350


def repair(z: Sequence[float], bounds: tuple[float, float], min_gap: float) -> tuple[float, float]:
    """The thresholds (x1, x2) a CMA-ES sample (x1, w) stands for, inside the bounds.

    Why (x1, w), not (x1, x2): the constraint x2 - x1 >= min_gap is then a box
    bound, which pycma handles itself (it adapts from its own unrepaired samples
    and converges onto a bound), and since the map is linear CMA-ES on (x1, w)
    is CMA-ES on (x1, x2) with another initial covariance.  Searched on (x1, x2)
    with sorting and widening instead, every sample closer to the diagonal than
    min_gap scores as the same thresholds: a flat strip along the diagonal, in
    which the search never narrows when the optimum lies on it (a wide min_gap
    and a landscape that prefers a narrow mid band).  Only x2 <= upper bound is
    left to repair here: x2 is clipped to it and x1 moved down to keep min_gap.
    """
    lo, hi = bounds
    x1 = min(max(float(z[0]), lo), hi - min_gap)
    x2 = min(x1 + max(float(z[1]), min_gap), hi)
    return min(x1, x2 - min_gap), x2


def _seed(*words: int) -> int:
    """A 32-bit seed from integer words (numpy SeedSequence), the same on every machine."""
    return int(np.random.SeedSequence([int(w) for w in words]).generate_state(1, np.uint32)[0])


# ---------------------------------------------------------------------- the search
class SwitchSearch:
    """CMA-ES over (x1, x2) with a per-generation history.

    One generation: `ask()` the repaired candidates, evaluate them (`evaluate`,
    through an executor), `tell(values)`; or all three with `step(fitness,
    executor)`. Save between generations (`state_dict`, or just the
    history file with `resume`), not between ask and tell.
    """

    def __init__(self, config: SwitchSearchConfig | None = None,
                 history_path: str | os.PathLike | None = None):
        import cma

        self.config = config = config or SwitchSearchConfig()
        self.history_path = None if history_path is None else Path(history_path)
        lo, hi = config.box
        options = {
            "bounds": [[lo, config.min_gap], [hi, hi - lo]],   # x1 in [lo, hi], w in [min_gap, hi - lo]
            "popsize": config.population,
            # cma takes seed 0 (and None) as "seed from the clock": never pass 0.
            "seed": _seed(config.seed, 0x43_4D_41) % (2**32 - 2) + 1,
            "verbose": -9, "verb_log": 0, "verb_disp": 0,  # no console output, no outcmaes/ files
            "maxiter": math.inf,  # training decides when to stop, not CMA-ES' default budget
        }
        self.es = cma.CMAEvolutionStrategy(list(to_search(config.x0)), config.sigma0, options)
        self.history: list[dict[str, Any]] = []
        self.best_x: tuple[float, float] | None = None
        self.best_cost = math.inf
        self._pending: list[np.ndarray] | None = None
        self._thresholds = repair(to_search(config.x0), config.box, config.min_gap)

    # ------------------------------------------------------------ state
    @property
    def generation(self) -> int:
        """Completed generations."""
        return len(self.history)

    @property
    def thresholds(self) -> tuple[float, float]:
        """(x1, x2) training uses now: x0 before the first generation, then the last record's."""
        return self._thresholds

    def threshold_distribution(self) -> tuple[np.ndarray, np.ndarray]:
        """The search distribution in thresholds' coordinates: mean (x1, x2) and covariance, m."""
        mean = THRESHOLDS_OF_SEARCH @ np.asarray(self.es.result.xfavorite, float)
        cov = THRESHOLDS_OF_SEARCH @ (self.es.sigma ** 2 * np.asarray(self.es.C, float)) @ THRESHOLDS_OF_SEARCH.T
        return mean, cov

    def threshold_spread(self, mean: np.ndarray, cov: np.ndarray) -> list[float]:
        """The standard deviations of x1 and x2 over SPREAD_DRAWS draws of the search distribution
        (`mean`, `cov`), each repaired into the bounds.  At an optimum on a bound (the widest bands
        the bounds allow, say) every draw beyond it repairs to the same thresholds: the distribution
        itself widens there without end, as nothing beyond the bound scores differently, while the
        thresholds it stands for have converged.  Inside the bounds this is its own spread."""
        c = self.config
        draws = np.random.default_rng(SPREAD_SEED).multivariate_normal(mean, cov, size=SPREAD_DRAWS, method="eigh")
        repaired = np.array([repair(to_search(x), c.box, c.min_gap) for x in draws])
        return [float(v) for v in repaired.std(axis=0)]

    def sample_thresholds(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 2) repaired draws from the search distribution the next candidates come from
        (mean, sigma^2 C), each coordinate's variance raised to at least `train_std_min`^2:
        where training episodes switch when the gating network observes the thresholds
        (`GoalConfig.observe_thresholds`)."""
        c = self.config
        mean, cov = self.threshold_distribution()
        cov = cov + np.diag(np.maximum(0.0, c.train_std_min ** 2 - np.diag(cov)))
        draws = rng.multivariate_normal(mean, cov, size=n, method="eigh")
        out = np.array([repair(to_search(x), c.box, c.min_gap) for x in draws]).reshape(n, 2)
        uniform = rng.uniform(size=n) < c.train_uniform_fraction
        if uniform.any():   # two sorted uniforms on [lo, hi - min_gap]: uniform over the feasible triangle
            lo, hi = c.bounds
            a = np.sort(rng.uniform(lo, hi - c.min_gap, size=(int(uniform.sum()), 2)), axis=1)
            out[uniform] = np.column_stack([a[:, 0], a[:, 1] + c.min_gap])
        return out

    def due(self, rl_iteration: int) -> bool:
        """Whether a generation runs after RL iteration `rl_iteration` (counted from 1)."""
        if self.config.schedule != "during_training":
            return False
        since = rl_iteration - self.config.warmup_iterations
        return since > 0 and since % self.config.rl_iterations_per_generation == 0

    def _episode_set(self, generation: int | None) -> int:
        """The word seeding `generation`'s episodes (default: the next): the generation, or one word
        for the whole search with `fixed_episodes`."""
        if self.config.fixed_episodes:
            return FIXED_EPISODES
        return self.generation if generation is None else generation

    def generation_seed(self, generation: int | None = None) -> int:
        """The seed candidates of `generation` (default: the next, 0-based) share under common random numbers."""
        return _seed(self.config.seed, self._episode_set(generation))

    def candidate_seed(self, index: int, generation: int | None = None) -> int:
        """Candidate `index`'s seed: the generation's under common random numbers, else its own."""
        if self.config.common_random_numbers:
            return self.generation_seed(generation)
        return _seed(self.config.seed, self._episode_set(generation), index + 1)

    # ------------------------------------------------------------ one generation
    def ask(self) -> list[tuple[float, float]]:
        """The generation's `population` candidates (x1, x2), repaired into the bounds."""
        if self._pending is None:
            self._pending = [np.array(x, dtype=float) for x in self.es.ask()]
        c = self.config
        return [repair(x, c.box, c.min_gap) for x in self._pending]

    def evaluate(self, fitness: Fitness, candidates: Sequence[tuple[float, float]],
                 executor: Executor | None = None) -> list[float]:
        """fitness(Candidate) of every candidate (x1, x2), through `executor` (default serial),
        each with its seed (`candidate_seed`), generation, index and the config's budget.
        `fitness` travels to the workers once per call (not once per candidate)."""
        c = self.config
        g = self.generation
        tasks = [(Candidate(float(x1), float(x2), seed=self.candidate_seed(i, g), generation=g, index=i,
                            updates=c.candidate_updates, eval_episodes=c.eval_episodes),)
                 for i, (x1, x2) in enumerate(candidates)]
        executor = executor or SerialExecutor()
        return [float(v) for v in executor.map(score_candidate, tasks, shared=fitness)]

    def tell(self, values: Sequence[float]) -> dict[str, Any]:
        """Finish the generation with the asked candidates' fitness; returns its record.

        Non-finite values count as the worst (+inf to CMA-ES, null in JSON).
        The record (also appended to `history` and written to `history_path`):
          generation            completed generations, from 1
          x1, x2                the thresholds training uses next: the repaired
                                CMA-ES mean (config `thresholds_from="mean"`, the
                                default: CMA-ES' own estimate of the optimum, a
                                recombination of the best half) or the best
                                candidate so far ("best": with a noisy RL fitness
                                this is the luckiest draw, and it sticks)
          mean                  the CMA-ES mean as (x1, x2), before repair
          sigma                 the CMA-ES step size
          stds                  the standard deviation of x1 and of x2 over the thresholds the search
                                distribution stands for (`threshold_spread`: its draws, repaired), m
          best_x, best_cost     the best candidate (repaired) and its fitness, so far
          generation_best_cost  the best fitness of this generation
          generation_mean_cost  the mean finite fitness of this generation (null if none is finite)
          seed                  the generation's seed (`generation_seed`)
          candidates            [[x1, x2, fitness], ...] as evaluated
        """
        if self._pending is None:
            raise SkillswitchError("SwitchSearch.tell: ask() first")
        candidates = self.ask()
        values = [float(v) for v in values]
        if len(values) != len(candidates):
            raise SkillswitchError(f"SwitchSearch.tell: {len(values)} fitness values for {len(candidates)} candidates")
        told = [v if math.isfinite(v) else math.inf for v in values]
        finite = [v for v in told if math.isfinite(v)]
        seed = self.generation_seed()
        self.es.tell(self._pending, told)
        self._pending = None
        i = int(np.argmin(told))
        if told[i] < self.best_cost:
            self.best_cost, self.best_x = told[i], candidates[i]
        mean, cov = self.threshold_distribution()
        c = self.config
        if c.thresholds_from == "best" and self.best_x is not None:
            self._thresholds = self.best_x
        else:
            self._thresholds = repair(to_search(mean), c.box, c.min_gap)
        record = {
            "generation": self.generation + 1,
            "x1": self._thresholds[0], "x2": self._thresholds[1],
            "mean": [float(v) for v in mean], "sigma": float(self.es.sigma),
            "stds": self.threshold_spread(mean, cov),
            "best_x": None if self.best_x is None else list(self.best_x),
            "best_cost": _json_number(self.best_cost),
            "generation_best_cost": _json_number(told[i]),
            "generation_mean_cost": _json_number(float(np.mean(finite)) if finite else math.inf),
            "seed": seed,
            "candidates": [[x1, x2, _json_number(v)] for (x1, x2), v in zip(candidates, told)],
        }
        self.history.append(record)
        if self.history_path is not None:
            self.write_history(self.history_path)
        return record

    def converged(self) -> bool:
        """Whether the last generation left both thresholds' standard deviations below `stop_std`."""
        return bool(self.history) and max(self.history[-1]["stds"]) < self.config.stop_std

    def step(self, fitness: Fitness, executor: Executor | None = None) -> dict[str, Any]:
        """One generation: ask, evaluate, tell; returns the record."""
        return self.tell(self.evaluate(fitness, self.ask(), executor))

    # ------------------------------------------------------------ files
    def write_history(self, path: str | os.PathLike) -> None:
        write_text_atomic(path, jsonio.dumps({"generations": self.history}, indent=1) + "\n")

    def state_dict(self) -> dict[str, np.ndarray]:
        """The search between generations as arrays (for a `.npz` checkpoint).

        `cma_es` is the pickled CMA-ES object (its random generator included),
        `history` the records as JSON, `config` the config as JSON.
        """
        if self._pending is not None:
            raise SkillswitchError("SwitchSearch.state_dict: a generation is half done (asked, not told)")
        return {"cma_es": np.frombuffer(pickle.dumps(self.es, protocol=pickle.HIGHEST_PROTOCOL), np.uint8),
                "history": np.asarray(json.dumps(self.history)),
                "config": np.asarray(json.dumps(to_dict(self.config), sort_keys=True))}

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Continue from a `state_dict()` of a search with the same config.

        The CMA-ES object is unpickled: load only checkpoints you wrote.
        """
        try:
            saved = json.loads(str(state["config"]))
            history = json.loads(str(state["history"]))
            es = pickle.loads(np.asarray(state["cma_es"], np.uint8).tobytes())
        except (KeyError, ValueError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
            raise SkillswitchError(f"not a switch-search state: {exc}") from None
        this = to_dict(self.config)
        # where candidates run does not change their fitness: a run may resume on another executor
        neutral = ("executor", "workers", "ray_address")
        if {k: v for k, v in saved.items() if k not in neutral} != {k: v for k, v in this.items() if k not in neutral}:
            raise SkillswitchError(f"switch-search state has another config: saved {saved}, this {this}")
        self.es, self._pending = es, None
        self._restore(history)

    def save(self, path: str | os.PathLike) -> None:
        save_npz_atomic(path, self.state_dict())

    @classmethod
    def load(cls, path: str | os.PathLike, config: SwitchSearchConfig | None = None,
             history_path: str | os.PathLike | None = None) -> SwitchSearch:
        search = cls(config, history_path)
        search.load_state_dict(load_npz(path))
        return search

    @classmethod
    def resume(cls, config: SwitchSearchConfig | None, history_path: str | os.PathLike) -> SwitchSearch:
        """Continue the search whose `cma_history.json` is at `history_path` (or start one if absent).

        Rebuilds the CMA-ES state by replaying the recorded generations: the
        same config and seed ask the same candidates, which are checked against
        the record, and are told the recorded fitness. Needs no pickle; fails
        with a SkillswitchError if the config or the cma version differs from
        the run that wrote the file.
        """
        search = cls(config)
        path = search.history_path = Path(history_path)
        if not path.is_file():
            return search
        search.history_path = None  # do not rewrite the file while replaying it
        try:
            history = json.loads(path.read_text())["generations"]
        except (ValueError, KeyError, TypeError) as exc:
            raise SkillswitchError(f"{path} is not a CMA-ES history: {exc}") from None
        for record in history:
            recorded = np.array([row[:2] for row in record["candidates"]], dtype=float)
            asked = np.array(search.ask(), dtype=float)
            if asked.shape != recorded.shape or not np.allclose(asked, recorded, rtol=0, atol=1e-9):
                raise SkillswitchError(
                    f"{path}: generation {record['generation']} does not replay (another config, seed or cma "
                    "version?); resume from a checkpoint (SwitchSearch.load) instead")
            search.tell([math.inf if row[2] is None else row[2] for row in record["candidates"]])
        search.history_path = path
        return search

    def _restore(self, history: list[dict[str, Any]]) -> None:
        self.history = history
        self.best_x, self.best_cost = None, math.inf
        self._thresholds = repair(to_search(self.config.x0), self.config.box, self.config.min_gap)
        if history:
            last = history[-1]
            self._thresholds = (last["x1"], last["x2"])
            if last["best_x"] is not None:
                self.best_x, self.best_cost = tuple(last["best_x"]), last["best_cost"]


def search_policy(policy_dir: str | os.PathLike, config: SwitchSearchConfig, history_path: str | os.PathLike,
                  executor: Executor | None = None, progress_bar: bool = True) -> SwitchSearch:
    """CMA-ES over the switch distances of the trained composite in `policy_dir` (one that observes
    them), the policy fixed: each candidate is the composite told its thresholds on
    `config.eval_episodes` episodes of its training task (`learn.fitness.RolloutFitness`, objective
    `config.fitness`), shared by the generation, or by the whole search with `config.fixed_episodes`.
    Runs until `config.generations` generations are done or `converged()`; resumes from, and rewrites after
    every generation, the history at `history_path`."""
    from tqdm import tqdm

    from skillswitch.learn.fitness import RolloutFitness
    from skillswitch.policies.multiskill import load_multiskill, trained_goal_config

    policy = load_multiskill(policy_dir)
    fitness = RolloutFitness(str(policy.path), trained_goal_config(policy).task_distribution(), config.fitness)
    search = SwitchSearch.resume(config, history_path)
    generations = config.generations
    with tqdm(total=generations, initial=min(search.generation, generations), desc="CMA-ES", unit="gen",
              disable=not progress_bar, dynamic_ncols=True) as bar:
        while search.generation < generations and not search.converged():
            record = search.step(fitness, executor)
            bar.update(1)
            bar.set_postfix(x=f"{record['x1']:.2f}/{record['x2']:.2f}", std=f"{max(record['stds']):.2f}")
    return search


def _json_number(v: float) -> float | None:
    return v if math.isfinite(v) else None


def score_candidate(candidate: Candidate, fitness: Fitness) -> float:
    """fitness(candidate): what an executor runs for each candidate, with the fitness shared."""
    return float(fitness(candidate))
