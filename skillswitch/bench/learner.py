"""SAC update throughput: ours (JAX) against Stable-Baselines3, on the trot task's sizes.

All learners use 256x256 MLPs, batch 128 and a replay buffer pre-filled with
random transitions. Their timing windows are interleaved over the repeats, so
load from other processes hits them alike, and the medians are reported.
SB3 samples its minibatches inside `train`; ours are sampled beforehand, as a
trainer can do while the previous `update_many` call runs.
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


def _ours(updates_per_call: int, seed: int) -> Callable[[], int]:
    import jax

    from skillswitch.learn import sac
    from skillswitch.learn.replay import ReplayBuffer

    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(FILL, OBS_DIM, ACT_DIM)
    buffer.add_batch(**_random_transitions(rng, FILL))
    # A few distinct stacks, already on the device, cycled through.
    stacks = [jax.device_put(buffer.sample(rng, BATCH, updates_per_call)) for _ in range(4)]
    config = sac.SACConfig(batch_size=BATCH)
    holder = {"state": sac.init(jax.random.PRNGKey(seed), OBS_DIM, ACT_DIM, config), "calls": 0}

    def run_chunk() -> int:
        batches = stacks[holder["calls"] % len(stacks)]
        holder["state"], metrics = sac.update_many(holder["state"], batches)
        holder["calls"] += 1
        # Wait for the result so the time counted is compute, not queueing.
        jax.block_until_ready(metrics)
        return updates_per_call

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
                policy_kwargs={"net_arch": [256, 256]}, device="cpu", seed=seed)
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
    """Median SAC updates/s of ours and of SB3, and their ratio.

    Each repeat times every learner for `seconds`, one after the other. SB3 is
    timed with torch on all cores and on one: when another process holds a
    core, torch's OpenMP threads wait on each other and the all-core rate
    collapses (~2 updates/s seen here), so SB3's rate is the better of the two
    and the ratio is against it.
    """
    cores = os.cpu_count() or 1
    thread_counts = sorted({1, cores})
    learners = {"ours": _ours(updates_per_call, seed=0)}
    # SB3 runs 10 steps per call: a window overshoots `seconds` by at most one call.
    for threads, run_chunk in _sb3(10, seed=0, thread_counts=thread_counts).items():
        learners[f"sb3_{threads}_threads"] = run_chunk
    rates: dict[str, list[float]] = {name: [] for name in learners}
    for _ in range(repeats):
        for name, run_chunk in learners.items():
            rates[name].append(_rate(run_chunk, seconds))
    median = {name: statistics.median(values) for name, values in rates.items()}
    sb3 = max(median[f"sb3_{t}_threads"] for t in thread_counts)
    result = {"ratio": median["ours"] / sb3, "ours": {"updates_per_s": median["ours"]},
              "sb3": {"updates_per_s": sb3, **{f"updates_per_s_{t}_threads": median[f"sb3_{t}_threads"]
                                               for t in thread_counts}}}
    # Other processes skew every number here: say how busy the machine was.
    result.update(updates_per_call=updates_per_call, batch_size=BATCH, hidden=[256, 256], obs_dim=OBS_DIM,
                  act_dim=ACT_DIM, repeats=repeats, seconds_per_measurement=seconds, cpu_count=cores,
                  load_avg_1min=os.getloadavg()[0])
    return result
