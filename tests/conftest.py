"""Shared fixtures: a folder of five small random experts, as `skillswitch train` would export them.

The tests run with the process-wide settings of skillswitch's commands (two XLA devices, one BLAS
thread, a headless GL backend), made before numpy, MuJoCo or JAX is first imported."""
from skillswitch import runtime

runtime.configure()

from pathlib import Path  # noqa: E402  (after the process-wide settings)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from skillswitch.policies.saved import save_policy
from skillswitch.tasks import task_config
from skillswitch.tasks.goal import EXPERTS
from skillswitch.tasks.skills import SkillTask, policy_metadata


def write_random_experts(directory: Path, seed: int = 0, hidden: int = 16, turning: tuple[str, ...] = (),
                         scale: float = 0.3, previous_action: tuple[str, ...] = (),
                         speed_commanded: tuple[str, ...] = (), desired_contact: tuple[str, ...] = ()) -> Path:
    """`directory/<skill>/policy.*` for the five experts, with random weights of std `scale`
    (0: every action 0, the robot stands) and real metadata; the experts named in `turning`
    take a yaw-rate command, those in `speed_commanded` a forward-speed command (and a yaw-rate
    command in [-2, 2] rad/s), those in `previous_action` observe their previous action, those in
    `desired_contact` their pattern's feet down."""
    rng = np.random.default_rng(seed)
    for name in EXPERTS:
        turn = {"yaw_rate_command_range": (-1.0, 1.0)} if name in turning else {}
        if name in speed_commanded:
            turn = {"yaw_rate_command_range": (-2.0, 2.0), "speed_command_range": (0.0, task_config(name).target_speed)}
        meta = policy_metadata(SkillTask(task_config(name, **turn, observe_previous_action=name in previous_action,
                                                     observe_desired_contact=name in desired_contact)))
        weights = {"w0": rng.normal(0, scale, (meta["obs_dim"], hidden)).astype(np.float32),
                   "b0": rng.normal(0, scale / 3, hidden).astype(np.float32),
                   "w1": rng.normal(0, scale, (hidden, 2 * meta["act_dim"])).astype(np.float32),
                   "b1": rng.normal(0, scale / 3, 2 * meta["act_dim"]).astype(np.float32),
                   "log_std_min": np.float32(-5), "log_std_max": np.float32(2)}
        save_policy(directory / name, weights, meta)
    return directory


@pytest.fixture
def random_experts_dir(tmp_path):
    return write_random_experts(tmp_path / "experts")
