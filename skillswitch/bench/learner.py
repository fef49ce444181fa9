"""SAC update throughput: ours (JAX) against Stable-Baselines3, on the trot task's sizes; and the
composite's update with its experts' outputs taken from the replay buffer against running the
experts on every sampled batch (`bench_composite`).

All learners use 256x256 MLPs, batch 128 and a replay buffer pre-filled with
random transitions. Their timing windows are interleaved over the repeats, so
load from other processes hits them alike, and the medians are reported.
SB3 samples its minibatches inside `train`; ours are sampled beforehand, as a
trainer can do while the previous `update_many` call runs.

A ratio to a peer says nothing of how close ours is to what this CPU can do, so
each round also measures the roofline: XLA's own count of one update's FLOPs,
hence the achieved GFLOP/s, against the fp32 and bf16 matmul rates of the
update's shapes (batch x 256 by 256 x 256) measured in the same round.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable

import numpy as np

from skillswitch.tasks.layout import skill_layout

OBS_DIM = skill_layout(periodic=True).dim  # a gait's observation
ACT_DIM = 12  # one target per joint
BATCH = 128
HIDDEN = 256   # both layers of every network
FILL = 20_000  # random transitions in each replay buffer


def _rate(run_chunk: Callable[[], int], seconds: float) -> float:
    """Updates per second of repeated `run_chunk()` calls (each returns its update count)."""
    done = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        done += run_chunk()
    return done / (time.perf_counter() - start)


def _random_transitions(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    return {"obs": rng.normal(size=(n, OBS_DIM)), "action": rng.uniform(-1, 1, (n, ACT_DIM)),
            "reward": rng.normal(size=n), "next_obs": rng.normal(size=(n, OBS_DIM)),
            "terminated": rng.random(n) < 0.01}


def update_flops(state, batches) -> float:
    """FLOPs of one SAC update, as XLA counts them in the compiled update (the scan of
    `update_many` counts its body once, so one update is what a compiled call reports)."""
    from skillswitch.learn import sac

    cost = sac._update_many.lower(state, sac.Batch.of(batches)).compile().cost_analysis()
    return float((cost[0] if isinstance(cost, list) else cost)["flops"])


def _ours(updates_per_call: int, seed: int) -> tuple[Callable[[], int], float]:
    import jax

    from skillswitch.learn import sac
    from skillswitch.learn.replay import ReplayBuffer

    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(FILL, OBS_DIM, ACT_DIM)
    buffer.add_batch(**_random_transitions(rng, FILL))
    # A few distinct stacks, already on the device, cycled through.
    stacks = [jax.device_put(buffer.sample(rng, BATCH, updates_per_call)) for _ in range(4)]
    state = sac.init(jax.random.PRNGKey(seed), OBS_DIM, ACT_DIM, sac.SACConfig(batch_size=BATCH))
    return _update_runner(state, stacks), update_flops(state, stacks[0])


def _update_runner(state, stacks: list) -> Callable[[], int]:
    """A chunk runner (for `_rate`) of `update_many` on a copy of `state`, cycling through `stacks` of
    batches (K, B, ...); it has run once, so its compile is not timed."""
    import jax

    from skillswitch.learn import sac

    holder = {"state": sac.copy_state(state), "calls": 0}

    def run_chunk() -> int:
        batches = stacks[holder["calls"] % len(stacks)]
        holder["state"], metrics = sac.update_many(holder["state"], batches)
        holder["calls"] += 1
        # Wait for the result so the time counted is compute, not queueing.
        jax.block_until_ready(metrics)
        return len(batches["reward"])

    run_chunk()  # compile
    return run_chunk


def _dummy_env():
    """A gymnasium env with the trot task's spaces; SB3 only needs the spaces here."""
    import gymnasium as gym

    class DummyEnv(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(OBS_DIM, np.float32), {}

        def step(self, action):
            return np.zeros(OBS_DIM, np.float32), 0.0, False, False, {}

    return DummyEnv()


def _sb3(gradient_steps: int, seed: int, thread_counts: list[int]) -> dict[int, Callable[[], int]]:
    """One SB3 SAC learner; a chunk runner per torch thread count."""
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    model = SAC("MlpPolicy", _dummy_env(), batch_size=BATCH, buffer_size=FILL, learning_starts=0,
                policy_kwargs={"net_arch": [HIDDEN, HIDDEN]}, device="cpu", seed=seed)
    model.set_logger(configure(folder=None, format_strings=[]))
    buffer = model.replay_buffer
    # SB3 keeps arrays shaped (size, n_envs, ...); fill them in place.
    for name, values in _random_transitions(np.random.default_rng(seed), FILL).items():
        target = {"obs": buffer.observations, "action": buffer.actions, "reward": buffer.rewards,
                  "next_obs": buffer.next_observations, "terminated": buffer.dones}[name]
        target[:] = values.reshape(target.shape)
    buffer.full = True

    def runner(threads: int) -> Callable[[], int]:
        def run_chunk() -> int:
            if torch.get_num_threads() != threads:
                torch.set_num_threads(threads)
            model.train(gradient_steps=gradient_steps, batch_size=BATCH)
            return gradient_steps
        return run_chunk

    runners = {threads: runner(threads) for threads in thread_counts}
    for run_chunk in runners.values():
        run_chunk()  # first-call setup
    return runners


def bench_learner(seconds: float = 3.0, repeats: int = 3, updates_per_call: int = 50) -> dict:
    """SAC updates/s of ours and of SB3 in `repeats` interleaved rounds, the median of the rounds'
    ratios, and the roofline (see the module's text).

    SB3 is timed with torch on all cores and on one: when another process holds a core, torch's
    OpenMP threads wait on each other and the all-core rate collapses (~2 updates/s seen here), so
    SB3's rate in a round is the better of the two and the ratio is against it.
    """
    from skillswitch.bench.calibration import matmul_gflops

    cores = os.cpu_count() or 1
    thread_counts = sorted({1, cores})
    ours, flops = _ours(updates_per_call, seed=0)
    learners = {"ours": ours}
    # SB3 runs 10 steps per call: a window overshoots `seconds` by at most one call.
    for threads, run_chunk in _sb3(10, seed=0, thread_counts=thread_counts).items():
        learners[f"sb3_{threads}_threads"] = run_chunk
    peaks = {"float32": lambda: matmul_gflops(BATCH, HIDDEN, "float32", seconds / 3),
             "bfloat16": lambda: matmul_gflops(BATCH, HIDDEN, "bfloat16", seconds / 3)}
    rates: dict[str, list[float]] = {name: [] for name in (*learners, *peaks)}
    for _ in range(repeats):
        for name, run_chunk in learners.items():
            rates[name].append(_rate(run_chunk, seconds))
        for dtype, measure in peaks.items():
            rates[dtype].append(measure())
    sb3 = [max(rates[f"sb3_{t}_threads"][i] for t in thread_counts) for i in range(repeats)]
    achieved = [r * flops / 1e9 for r in rates["ours"]]
    median = statistics.median
    result = {
        "ratio": median(o / p for o, p in zip(rates["ours"], sb3)),
        "ratio_per_round": [o / p for o, p in zip(rates["ours"], sb3)],
        "ours": {"updates_per_s": median(rates["ours"]), "gflop_per_update": flops / 1e9,
                 "achieved_gflops": median(achieved)},
        "sb3": {"updates_per_s": median(sb3), **{f"updates_per_s_{t}_threads": median(rates[f"sb3_{t}_threads"])
                                                 for t in thread_counts}},
        "roofline": {"fp32_matmul_gflops": median(rates["float32"]), "bf16_matmul_gflops": median(rates["bfloat16"]),
                     "matmul_shape": [BATCH, HIDDEN, HIDDEN],
                     "fraction_of_peak": median(a / p for a, p in zip(achieved, rates["float32"]))}}
    # Other processes skew every number here: say how busy the machine was.
    result.update(updates_per_call=updates_per_call, batch_size=BATCH, hidden=[HIDDEN, HIDDEN], obs_dim=OBS_DIM,
                  act_dim=ACT_DIM, repeats=repeats, seconds_per_measurement=seconds, cpu_count=cores,
                  load_avg_1min=os.getloadavg()[0])
    return result


def bench_composite(experts: str = "policies", seconds: float = 3.0, repeats: int = 3,
                    updates_per_call: int = 50) -> dict:
    """The composite's SAC updates/s (the gating network over the frozen experts in folder `experts`,
    the installed multiskill-command recipe's networks and batch) in `repeats` interleaved rounds:
    taking each transition's experts' Gaussians from the batch, as training does (the replay buffer
    keeps them, `learn.multiskill`), against running the five experts on every sampled batch, as
    acting does.  Both updates compute the same thing; reported are each one's rate and XLA's FLOPs,
    and the median of the rounds' ratios."""
    import tempfile

    import jax

    from skillswitch.config import recipe
    from skillswitch.learn.multiskill import MultiSkillTrainee, multiskill_run_config

    config = multiskill_run_config(experts, recipe("multiskill-command"))
    with tempfile.TemporaryDirectory() as out:
        trainee = MultiSkillTrainee(config, out)
    rng = np.random.default_rng(0)
    start = trainee.task.reset()   # goal-task observations, jittered: the experts' inputs in their range
    obs_dim, batch = trainee.task.obs_dim, config.sac.batch_size

    def observations():
        rows = start[rng.integers(0, len(start), (updates_per_call, batch))]
        return (rows + rng.normal(0, 0.05, rows.shape)).astype(np.float32)

    def kept(obs):
        return np.asarray(trainee.pack_experts(obs.reshape(-1, obs_dim))).reshape(*obs.shape[:2], -1)

    stacks = []
    for _ in range(4):   # a few distinct stacks, already on the device, cycled through
        obs, next_obs = observations(), observations()
        stacks.append(jax.device_put({
            "obs": obs, "next_obs": next_obs, "reward": rng.normal(size=obs.shape[:2]).astype(np.float32),
            "action": rng.uniform(-1, 1, (*obs.shape[:2], trainee.task.act_dim)).astype(np.float32),
            "terminated": np.zeros(obs.shape[:2], np.float32),
            "actor_inputs": kept(obs), "next_actor_inputs": kept(next_obs)}))
    recomputed = [{k: v for k, v in b.items() if k not in ("actor_inputs", "next_actor_inputs")} for b in stacks]
    state = trainee.init_state(jax.random.PRNGKey(0))
    flops = {"kept": update_flops(state, stacks[0]), "recomputed": update_flops(state, recomputed[0])}

    runners = {"kept": _update_runner(state, stacks), "recomputed": _update_runner(state, recomputed)}
    rates: dict[str, list[float]] = {name: [] for name in runners}
    for _ in range(repeats):
        for name, run_chunk in runners.items():
            rates[name].append(_rate(run_chunk, seconds))
    median = statistics.median
    return {"speedup": median(k / r for k, r in zip(rates["kept"], rates["recomputed"])),
            "speedup_per_round": [k / r for k, r in zip(rates["kept"], rates["recomputed"])],
            **{name: {"updates_per_s": median(rates[name]), "gflop_per_update": flops[name] / 1e9}
               for name in runners},
            "experts": str(experts), "batch_size": batch, "updates_per_call": updates_per_call, "repeats": repeats,
            "seconds_per_measurement": seconds, "cpu_count": os.cpu_count() or 1, "load_avg_1min": os.getloadavg()[0]}
