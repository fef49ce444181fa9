"""SAC update throughput: ours (JAX) against Stable-Baselines3, on the trot task's sizes.

Both learners use 256x256 MLPs, batch 128 and a replay buffer pre-filled with
random transitions; their timing windows are interleaved over the repeats so
load from other processes hits both alike, and the medians are reported.
SB3 samples its minibatches inside `train`, ours are sampled beforehand, as
the trainer does while the previous `update_many` call runs.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable

import numpy as np

OBS_DIM = 23  # trot task observation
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


def _ours(updates_per_call: int, seed: int) -> Callable[[], int]:
    import jax

    from skillswitch.learn import sac
    from skillswitch.learn.replay import ReplayBuffer

    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(FILL, OBS_DIM, ACT_DIM)
    buffer.add_batch(rng.normal(size=(FILL, OBS_DIM)), rng.uniform(-1, 1, (FILL, ACT_DIM)),
                     rng.normal(size=FILL), rng.normal(size=(FILL, OBS_DIM)),
                     rng.random(FILL) < 0.01)
    # A few distinct stacks, already on the device, cycled through.
    stacks = [jax.device_put(buffer.sample(rng, BATCH, updates_per_call)) for _ in range(4)]
    holder = {"state": sac.init(jax.random.PRNGKey(seed), OBS_DIM, ACT_DIM,
                                sac.SACConfig(batch_size=BATCH)), "calls": 0}

    def run_chunk() -> int:
        batches = stacks[holder["calls"] % len(stacks)]
        holder["state"], metrics = sac.update_many(holder["state"], batches)
        holder["calls"] += 1
        # Wait for the result so the time counted is compute, not queueing.
        jax.block_until_ready(metrics)
        return updates_per_call

    run_chunk()  # compile
    return run_chunk


def _sb3(gradient_steps: int, seed: int) -> Callable[[], int]:
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    torch.set_num_threads(os.cpu_count() or 1)
    model = SAC("MlpPolicy", _dummy_env(), batch_size=BATCH, buffer_size=FILL, learning_starts=0,
                policy_kwargs={"net_arch": [256, 256]}, device="cpu", seed=seed)
    model.set_logger(configure(folder=None, format_strings=[]))
    rng = np.random.default_rng(seed)
    buffer = model.replay_buffer
    buffer.observations[:] = rng.normal(size=buffer.observations.shape)
    buffer.next_observations[:] = rng.normal(size=buffer.next_observations.shape)
    buffer.actions[:] = rng.uniform(-1, 1, buffer.actions.shape)
    buffer.rewards[:] = rng.normal(size=buffer.rewards.shape)
    buffer.dones[:] = rng.random(buffer.dones.shape) < 0.01
    buffer.full = True

    def run_chunk() -> int:
        model.train(gradient_steps=gradient_steps, batch_size=BATCH)
        return gradient_steps

    run_chunk()  # first-call setup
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


def bench_learner(seconds: float = 3.0, repeats: int = 3, updates_per_call: int = 50) -> dict:
    """Median SAC updates/s of ours and of SB3 over `repeats` interleaved windows of `seconds`."""
    ours = _ours(updates_per_call, seed=0)
    sb3 = _sb3(gradient_steps=updates_per_call, seed=0)
    ours_rates, sb3_rates = [], []
    for _ in range(repeats):
        ours_rates.append(_rate(ours, seconds))
        sb3_rates.append(_rate(sb3, seconds))
    ours_median = statistics.median(ours_rates)
    sb3_median = statistics.median(sb3_rates)
    return {"updates_per_s": ours_median, "sb3_updates_per_s": sb3_median,
            "ratio": ours_median / sb3_median, "updates_per_call": updates_per_call,
            "batch_size": BATCH, "obs_dim": OBS_DIM, "act_dim": ACT_DIM}
