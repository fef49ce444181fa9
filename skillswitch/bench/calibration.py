"""What this machine can do today: raw MuJoCo policy steps/s and XLA matmul GFLOP/s.

This machine's speed drifts by a factor of two or more from day to day, so a wall-clock figure
says little alone.  A run records these two rates beside its times (`pipeline.json`), and
`scaled_to_reference` turns a time into what it would have been on a reference machine that
steps `REFERENCE_POLICY_STEPS_PER_S` raw policy steps a second, so that runs on different days
compare; the learner's roofline (`bench learner`) divides its achieved GFLOP/s by the matmul
rate measured in the same run.
"""
from __future__ import annotations

import functools
import time
from datetime import datetime, timezone

import mujoco
import numpy as np

# The reference machine: raw `mj_step(nstep=40)` on one core at 1,500 policy steps/s, the middle of
# the 900-2,400 this project's 2-core development machine gives from day to day.
REFERENCE_POLICY_STEPS_PER_S = 1500.0
SUBSTEPS = 40   # physics steps per policy step (25 Hz policy, 1 kHz physics)
EPISODE_STEPS = 25   # policy steps the raw loop runs from its keyframe before starting again


def mj_step_rate(seconds: float = 1.0) -> float:
    """Raw `mj_step(nstep=40)` policy steps per second of one A1 standing on the floor, one core."""
    from skillswitch.robot import load_model

    model = load_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    home = model.key("home").id

    def episode():   # 1 s from the keyframe: the robot settles, never drifts far
        mujoco.mj_resetDataKeyframe(model, data, home)
        for _ in range(EPISODE_STEPS):
            mujoco.mj_step(model, data, nstep=SUBSTEPS)

    episode()   # first-call setup outside the timing
    return EPISODE_STEPS * _best_rate(episode, seconds)


def _best_rate(call, seconds: float, rounds: int = 3) -> float:
    """The fastest of `rounds` measurements of `call`s per second, `seconds` in all: the machine's
    rate with the least of whatever else shares it, which is what a peak is."""
    best = 0.0
    for _ in range(rounds):
        calls, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds / rounds or not calls:
            call()
            calls += 1
        best = max(best, calls / elapsed)
    return best


def matmul_gflops(rows: int, width: int, dtype: str = "float32", seconds: float = 1.0) -> float:
    """XLA's GFLOP/s for (rows, width) @ (width, width) products in `dtype` (float32, or bfloat16 with
    float32 accumulation, as the learner's bf16 layers compute): 32 products a call, each feeding the
    next as an MLP's layers do, so that neither the call's overhead nor memory traffic counts and
    XLA cannot drop a product."""
    products, x, w = _matmul_chain(rows, width, dtype)
    products(x, w).block_until_ready()
    return 2.0 * rows * width * width * MATMUL_CHAIN * _best_rate(lambda: products(x, w).block_until_ready(),
                                                                  seconds) / 1e9


MATMUL_CHAIN = 32   # products per timed call


@functools.lru_cache(maxsize=8)
def _matmul_chain(rows: int, width: int, dtype: str):
    """(the jitted chain of products, its operands) for `matmul_gflops`, built once per shape and dtype
    in a process: a pipeline calibrates at every session's start and end and `bench learner` in every
    round, and a jit made anew each call is traced and looked up in the compilation cache each time."""
    import jax
    import jax.numpy as jnp

    dt = jnp.dtype(dtype)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    x = jax.random.normal(keys[0], (rows, width), jnp.float32)
    w = jax.random.normal(keys[1], (MATMUL_CHAIN, width, width), jnp.float32) / np.sqrt(width)   # unit gain per layer

    @jax.jit
    def products(x, w):
        for i in range(MATMUL_CHAIN):
            x = jnp.dot(x.astype(dt), w[i].astype(dt), preferred_element_type=jnp.float32)
        return x

    return products, x, w


def machine_calibration(seconds: float = 1.0) -> dict:
    """Both rates now, with the time they were taken: `pipeline.json` records one at a run's start and
    one at its end."""
    return {"measured_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "mj_step_policy_steps_per_s": round(mj_step_rate(seconds), 1),
            "fp32_matmul_gflops": round(matmul_gflops(1024, 256, "float32", seconds), 1)}


def scaled_to_reference(wall_clock_s: float, policy_steps_per_s: float) -> float:
    """`wall_clock_s` measured where raw MuJoCo ran `policy_steps_per_s`, as the reference machine's
    time: a stage is simulation-bound more than anything else here, so it scales with that rate."""
    return wall_clock_s * policy_steps_per_s / REFERENCE_POLICY_STEPS_PER_S
