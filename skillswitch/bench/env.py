"""`skillswitch bench env`: our env's policy steps/s against a raw MuJoCo loop.

Both loops run on the same compiled A1 model in one process, interleaved over
`repeats` rounds so machine noise hits both alike; the median of each is
reported.  The env loop includes everything a policy step costs: action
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


def _rate(step, seconds: float) -> float:
    n, start = 0, time.perf_counter()
    while True:
        for _ in range(50):
            step()
        n += 50
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return n / elapsed


def bench_env(task: str = "trot", seconds: float = 3.0, repeats: int = 3) -> dict:
    env = skillswitch.make(task, terminate_on_fall=False)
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

    env_rates, raw_rates = [], []
    for _ in range(max(1, repeats)):
        env_rates.append(_rate(env_step, seconds))
        raw_rates.append(_rate(raw_step, seconds))
    env_rate, raw_rate = statistics.median(env_rates), statistics.median(raw_rates)
    return {
        "task": task,
        "env_steps_per_s": round(env_rate, 1),
        "raw_steps_per_s": round(raw_rate, 1),
        "ratio": round(env_rate / raw_rate, 3),
        "repeats": repeats,
        "seconds_per_measurement": seconds,
    }
