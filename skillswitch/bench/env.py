"""`skillswitch bench env`: our env's policy steps/s against a raw MuJoCo loop.

Both loops run on the same compiled A1 model in one process, alternating in
blocks of 25 steps, so that the machine's speed, which drifts by tens of
percent over seconds here, is the same for both; each of `repeats` rounds gives
a rate for each loop, and the medians are reported.  The env loop includes everything a policy step costs: action
mapping, 40 physics steps, the RobotState snapshot, observation, all reward
terms and termination (batch of 1, through the gymnasium API).  The raw loop is
`mj_step(model, data, nstep=40)` and nothing else.
"""
from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np

import skillswitch


def _interleaved_rates(step_a, step_b, seconds: float, block: int = 25) -> tuple[float, float]:
    """Steps per second of two loops timed in alternating blocks for `seconds` in all."""
    time_a = time_b = 0.0
    n = 0
    while time_a + time_b < seconds:
        start = time.perf_counter()
        for _ in range(block):
            step_a()
        middle = time.perf_counter()
        for _ in range(block):
            step_b()
        time_a += middle - start
        time_b += time.perf_counter() - middle
        n += block
    return n / time_a, n / time_b


def bench_env(task: str = "trot", seconds: float = 3.0, repeats: int = 3) -> dict:
    # falls do not end goal episodes; single skills are kept from ending theirs
    env = skillswitch.make(task) if task == "goal" else skillswitch.make(task, terminate_on_fall=False)
    env.reset(seed=0)
    # a fixed small action keeps the robot in a realistic contact state without falling
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    model, data = env.task.sim.models[0], env.task.sim.datas[0]
    steps = [0]

    def env_step():
        steps[0] += 1
        if steps[0] % env.config.episode_steps == 0:
            env.reset()
        env.step(action)

    raw_model = model
    raw_data = mujoco.MjData(raw_model)
    mujoco.mj_copyData(raw_data, raw_model, data)

    def raw_step():
        mujoco.mj_step(raw_model, raw_data, nstep=40)

    env_step(), raw_step()  # warm up
    rounds = [_interleaved_rates(env_step, raw_step, seconds) for _ in range(max(1, repeats))]
    env_rate = statistics.median(r[0] for r in rounds)
    raw_rate = statistics.median(r[1] for r in rounds)
    return {
        "task": task,
        "env_steps_per_s": round(env_rate, 1),
        "raw_steps_per_s": round(raw_rate, 1),
        "ratio": round(env_rate / raw_rate, 3),
        "repeats": repeats,
        "seconds_per_measurement": seconds,
    }
