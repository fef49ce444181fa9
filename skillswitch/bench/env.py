"""`skillswitch bench env`: our env's policy steps/s against a raw MuJoCo loop, at batch 1 and 8.

Both loops run on the same compiled A1 model in one process, alternating in
blocks of 25 steps, so that the machine's speed, which drifts by tens of
percent over seconds here, is the same for both; each of `repeats` rounds gives
a rate for each loop, and the medians are reported.  The env loop includes everything a policy step costs: action
mapping, 40 physics steps, the RobotState snapshot, observation, all reward
terms and termination.  Batch 1 goes through the gymnasium API (`skillswitch.make`);
batch 8 is the task core that training steps (`train.num_envs` robots), whose
robots step on `sim_threads()` threads.  The raw loop is `mj_step(model, data, nstep=40)`
for each robot, one after the other, and nothing else; rates are robot-steps per second.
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


BATCHES = (1, 8)   # one robot (a user's env) and the training batch


def _raw_loop(model, datas):
    def raw_step():
        for data in datas:
            mujoco.mj_step(model, data, nstep=40)
    return raw_step


def _batch_loops(task: str, batch: int):
    """(env_step, raw_step) for `batch` robots: each call advances every robot one policy step."""
    from skillswitch.registry import task_core

    # falls do not end goal episodes; single skills are kept from ending theirs
    overrides = {} if task == "goal" else {"terminate_on_fall": False}
    if batch == 1:
        env = skillswitch.make(task, **overrides)
        env.reset(seed=0)
        core, episode_steps = env.task, env.config.episode_steps
        # a fixed small action keeps the robot in a realistic contact state without falling
        action = np.zeros(env.action_space.shape, dtype=np.float32)

        def advance():
            env.step(action)

        def reset():
            env.reset()
    else:
        core = task_core(task, batch, None, overrides)
        core.reset()
        episode_steps = core.config.episode_steps
        actions = np.zeros((batch, 12), dtype=np.float32)

        def advance():
            core.step(actions)

        def reset():
            core.reset()
    steps = [0]

    def env_step():
        steps[0] += 1
        if steps[0] % episode_steps == 0:
            reset()
        advance()

    model = core.sim.models[0]
    datas = []
    for data in core.sim.datas:
        raw = mujoco.MjData(model)
        mujoco.mj_copyData(raw, model, data)
        datas.append(raw)
    return env_step, _raw_loop(model, datas)


def bench_env(task: str = "trot", seconds: float = 3.0, repeats: int = 3) -> dict:
    from skillswitch.sim.physics import sim_threads

    result: dict = {"task": task}
    for batch in BATCHES:
        env_step, raw_step = _batch_loops(task, batch)
        env_step(), raw_step()  # warm up
        rounds = [_interleaved_rates(env_step, raw_step, seconds) for _ in range(max(1, repeats))]
        env_rate = batch * statistics.median(r[0] for r in rounds)
        raw_rate = batch * statistics.median(r[1] for r in rounds)
        result[f"batch_{batch}"] = {"env_steps_per_s": round(env_rate, 1), "raw_steps_per_s": round(raw_rate, 1),
                                    "ratio": round(env_rate / raw_rate, 3)}
    result.update(sim_threads=min(max(BATCHES), sim_threads()), repeats=repeats, seconds_per_measurement=seconds)
    return result
