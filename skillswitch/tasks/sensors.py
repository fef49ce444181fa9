"""What a real A1 measures: sensor noise, bias and delay, and a task observed through them.

The simulator's RobotState is exact.  A real A1 measures its trunk's orientation (the
gravity direction in the base frame) and angular velocity with an IMU, its joints with
encoders and its foot contacts with foot force sensors; it does not measure the trunk's
linear velocity.  `SensorConfig` says how wrong the measurements are (off by default: the
readings are the simulator's state, exactly), and `SensedTask` wraps a task core (either
task) so its policy observes the measured state blocks (`tasks.layout.STATE_BLOCKS`) and,
given a velocity estimator, the estimate instead of the true `lin_vel_heading`.  Rewards,
terminations and info stay the simulation's: what is judged is what the robot really did.

Both task configs' `sensor_noise`, `velocity` and `estimator` (`sensing_field`) let a recipe
train through them too: `training_task` wraps the training task (the learners' and the switch
search's) in a SensedTask when they ask for it, and leaves it as it is when they do not.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skillswitch.config import build, field, integer, load_yaml, non_negative, validate
from skillswitch.errors import SkillswitchError
from skillswitch.tasks.layout import ESTIMATOR_HISTORY, ESTIMATOR_LAYOUT, write_estimator_input, write_state


@dataclass(frozen=True)
class SensorConfig:
    gyro_noise: float = field(0.0, "IMU angular velocity: white noise, std rad/s per axis and step", non_negative, ">= 0")
    gyro_bias: float = field(0.0, "IMU angular velocity: a bias held for the episode, drawn with this std rad/s per axis",
                             non_negative, ">= 0")
    gravity_noise: float = field(0.0, "IMU gravity direction: noise per component (the vector is renormalised), "
                                      "std (about rad of tilt)", non_negative, ">= 0")
    joint_pos_noise: float = field(0.0, "joint encoders: noise, std rad", non_negative, ">= 0")
    joint_vel_noise: float = field(0.0, "joint velocities: noise, std rad/s", non_negative, ">= 0")
    delay_steps: int = field(0, "observation delay in policy steps (1: the policy sees the readings of 40 ms ago)",
                             lambda x: integer(0)(x) and x <= 1, "0 or 1")

    def __post_init__(self):
        validate(self)

    @property
    def exact(self) -> bool:
        """Whether the readings are the simulator's state, unchanged."""
        return self == SensorConfig()


# An A1-like IMU and encoders at the 25 Hz policy rate.  The gyro's white noise and bias are
# those of a consumer MEMS IMU after the A1's own filtering (~3 deg/s, bias ~1 deg/s); the
# gravity direction ~1 deg; the encoders resolve far below 0.005 rad, but backlash and
# flexibility make the joint angle the foot sees less certain; joint velocities come from
# differencing the encoders and are the noisiest reading.  For comparison, legged_gym's
# sim-to-real noise for the A1 is uniform in +-0.2 rad/s, +-0.05, +-0.01 rad, +-1.5 rad/s.
DEFAULT_NOISE = SensorConfig(gyro_noise=0.05, gyro_bias=0.02, gravity_noise=0.02, joint_pos_noise=0.005,
                             joint_vel_noise=0.3)
NOISE_PRESETS = {"none": SensorConfig(), "default": DEFAULT_NOISE}


def sensor_config(spec: str | dict | SensorConfig | None) -> SensorConfig:
    """`--sensor-noise`: "none", "default", a YAML file of SensorConfig fields, a mapping, or a config."""
    if spec is None:
        return SensorConfig()
    if isinstance(spec, SensorConfig):
        return spec
    if isinstance(spec, dict):
        return build(SensorConfig, spec)
    if spec in NOISE_PRESETS:
        return NOISE_PRESETS[spec]
    if not Path(spec).is_file():
        raise SkillswitchError(f"sensor noise {spec!r} is neither {' nor '.join(NOISE_PRESETS)} nor a YAML file")
    return build(SensorConfig, load_yaml(spec))


@dataclass
class Readings:
    """One snapshot as measured, (N, ...) arrays with RobotState's field names (so
    `tasks.layout.write_state` and `sim.odometry` read either)."""

    gravity_base: np.ndarray
    ang_vel_base: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    foot_contact: np.ndarray       # the foot force sensors, taken as exact
    lin_vel_heading: np.ndarray    # not measured: the truth of the same snapshot (or the estimate, see SensedTask)

    def put(self, other: Readings, idx) -> None:
        """Rows `idx` of every field from `other`."""
        for f in dataclasses.fields(self):
            getattr(self, f.name)[idx] = getattr(other, f.name)[idx]

    def copy(self) -> Readings:
        return Readings(**{f.name: getattr(self, f.name).copy() for f in dataclasses.fields(self)})


Estimator = Callable[[np.ndarray], np.ndarray]   # (N, ESTIMATOR_LAYOUT.dim) -> (N, 3) lin_vel_heading


class SensedTask:
    """A task core (`SkillTask`, `GoalTask`) whose policy observes through sensors.

    Same protocol as the task (`reset`, `observe`, `step`; every other attribute is the
    task's).  After each step and reset the current snapshot is measured once (noise drawn
    once, so observing it again gives the same observation); `observe` then writes the
    measured state blocks over the task's own, and with `estimator` the estimate of
    `lin_vel_heading` from the measured history (`estimator_input`).  With the exact sensors
    and no estimator the observations are the task's, bit for bit.
    """

    def __init__(self, task, sensors: SensorConfig | None = None, estimator: Estimator | None = None,
                 seed: int | np.random.Generator | None = None):
        self.task = task
        self.sensors = sensors or SensorConfig()
        self.estimator = estimator
        self.rng = np.random.default_rng(seed)
        self.bias = np.zeros((task.num, 3))
        first = self._measure(task.sim.state)
        self.history = [first.copy() for _ in range(ESTIMATOR_HISTORY)]   # what the policy saw now, 1, 2 steps ago
        self._latest = first.copy()                                        # the newest readings (seen next step with a delay)
        self._estimate()

    def __getattr__(self, name):
        if name == "task":   # not yet set (copying, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.task, name)

    # ------------------------------------------------------------ measuring
    def _measure(self, s) -> Readings:
        c, rng, n = self.sensors, self.rng, s.num
        out = Readings(s.gravity_base.copy(), s.ang_vel_base.copy(), s.joint_pos.copy(), s.joint_vel.copy(),
                       s.foot_contact.copy(), s.lin_vel_heading.copy())
        if c.gravity_noise > 0:
            g = out.gravity_base + rng.normal(0.0, c.gravity_noise, (n, 3))
            out.gravity_base = g / np.linalg.norm(g, axis=1, keepdims=True)
        if c.gyro_noise > 0 or c.gyro_bias > 0:
            out.ang_vel_base = out.ang_vel_base + self.bias + rng.normal(0.0, c.gyro_noise, (n, 3))
        if c.joint_pos_noise > 0:
            out.joint_pos = out.joint_pos + rng.normal(0.0, c.joint_pos_noise, out.joint_pos.shape)
        if c.joint_vel_noise > 0:
            out.joint_vel = out.joint_vel + rng.normal(0.0, c.joint_vel_noise, out.joint_vel.shape)
        return out

    def _estimate(self) -> None:
        """The readings the policy sees now, with the estimated velocity if there is an estimator."""
        self.seen = self.history[0].copy()
        self.estimate = None
        if self.estimator is not None:
            self.estimate = np.asarray(self.estimator(self.estimator_input()), dtype=float)
            self.seen.lin_vel_heading = self.estimate

    def estimator_input(self) -> np.ndarray:
        """(N, ESTIMATOR_LAYOUT.dim) float32: the estimator's input from the measured history."""
        x = np.empty((self.task.num, ESTIMATOR_LAYOUT.dim), dtype=np.float32)
        write_estimator_input(x, self.history)
        return x

    # ------------------------------------------------------------ the task protocol
    def observe(self, s) -> np.ndarray:
        """The task's observation of the current snapshot, its state blocks as measured."""
        obs = self.task.observe(s)
        write_state(obs, self.task.layout, self.seen)
        return obs

    def reset(self, idx=None) -> np.ndarray:
        idx = np.arange(self.task.num) if idx is None else np.atleast_1d(idx)
        self.task.reset(idx)
        self.bias[idx] = self.rng.normal(0.0, self.sensors.gyro_bias, (len(idx), 3)) if self.sensors.gyro_bias > 0 else 0.0
        fresh = self._measure(self.task.sim.state)
        for readings in (*self.history, self._latest):   # a new episode has no past: its first readings, repeated
            readings.put(fresh, idx)
        self._estimate()
        return self.observe(self.task.sim.state)

    def step(self, actions):
        _, reward, terminated, truncated, info = self.task.step(actions)
        fresh = self._measure(self.task.sim.state)
        seen = self._latest if self.sensors.delay_steps else fresh
        self._latest = fresh
        self.history = [seen, *self.history[:-1]]
        self._estimate()
        return self.observe(self.task.sim.state), reward, terminated, truncated, info


def sensing(sensors: SensorConfig, estimator: Estimator | None = None, seed: int = 0):
    """`wrap(task)` for the evaluations (`evaluate.rollout.run_episodes`, `evaluate.multiskill.goal_batch`):
    the task observed through `sensors`, with `estimator`'s velocity if given; None where that
    would change nothing (exact sensors, true velocity), so such evaluations are today's exactly."""
    if sensors.exact and estimator is None:
        return None
    return lambda task: SensedTask(task, sensors, estimator, seed)


VELOCITY_SOURCES = ("true", "estimated")
# The task configs' sensing fields as the simulator gives them: what the evaluations build their task with
# (they observe through sensors only where `sensing` wraps the task)
EXACT_SENSING = {"sensor_noise": "none", "velocity": "true", "estimator": None}


def sensing_field(name: str):
    """Field `name` (sensor_noise, velocity, estimator) of both task configs (TaskConfig, GoalConfig): what
    the policy observes while it trains (`training_task`); a new one per call, as each dataclass needs."""
    if name == "sensor_noise":
        return field("none", "sensor noise the policy trains with (tasks.sensors): " + " or ".join(NOISE_PRESETS),
                     lambda x: x in NOISE_PRESETS, " or ".join(NOISE_PRESETS))
    if name == "velocity":
        # YAML reads a bare `true` as the boolean: it means "true" here
        return field("true", "the trunk velocity the policy trains on: true (the simulator's) or estimated (the "
                     "estimator's, from the measured history)", lambda x: x is True or x in VELOCITY_SOURCES,
                     " or ".join(VELOCITY_SOURCES))
    return field(None, "the velocity estimator's folder (velocity: estimated), relative to the recipe that names it",
                 lambda x: x is None or (isinstance(x, str) and bool(x)), "None or a folder")


def check_sensing(config) -> None:
    """In a task config's __post_init__, after `validate`: `velocity: true` as the string, and an
    estimator exactly when the velocity is estimated."""
    if config.velocity is True:
        object.__setattr__(config, "velocity", "true")
    if (config.velocity == "estimated") != (config.estimator is not None):
        raise SkillswitchError(f"{type(config).__name__}: velocity: estimated needs an estimator folder, and an "
                               f"estimator is used only then; got velocity={config.velocity!r}, "
                               f"estimator={config.estimator!r}")


def training_task(task):
    """`task` (a task core) as its policy trains on it: through the sensor noise and with the velocity
    its config names, or `task` itself for the exact sensors and the true velocity, so a nominal run is
    today's.  The noise draws from a stream spawned off the task's rng, which that leaves alone."""
    c = task.config
    if c.sensor_noise == "none" and c.velocity == "true":
        return task
    estimator = None
    if c.velocity == "estimated":
        from skillswitch.policies.estimator import load_estimator

        estimator = load_estimator(c.estimator)
    return SensedTask(task, NOISE_PRESETS[c.sensor_noise], estimator, seed=task.rng.spawn(1)[0])
