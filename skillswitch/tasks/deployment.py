"""Deployment conditions: what a real A1 brings that the nominal model does not, drawn per episode.

`DeploymentConfig` says how far each condition ranges (nominal by default: the simulation is
today's, bit for bit).  It is a field of both task configs (`TaskConfig.deployment`,
`GoalConfig.deployment`), so every recipe can set it, and both task cores hand it to
`DeploymentConditions`, the one code path that draws each robot's conditions when its episode
starts (from a stream spawned off the task's rng, so the episodes' starts, goals and clock
phases are the same whatever the conditions) and puts them into the simulation:

  * the action latency and whole-step delay into `A1Batch.set_action_delay`: the new joint
    targets reach the PD k of the 40 physics steps into the policy step (sub-step resolution,
    the 5-20 ms of a real A1's sensing, inference and UDP command), optionally one policy step
    later still;
  * floor friction into `A1Batch.set_friction`;
  * the model's quantities (joint damping, friction loss and armature, link masses, trunk CoM,
    PD gains, torque limits, default-pose offsets, contact softness) into each robot's own
    MjModel (`sim.variation`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skillswitch.config import build, field, finite_number, load_yaml, number_in, validate
from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import NUM_JOINTS, PHYSICS_HZ, SUBSTEPS
from skillswitch.sim.variation import ModelVariation, Variation

# The largest latency that still lands inside the policy step: the last physics step's targets.
LATENCY_MAX_MS = 1000.0 * (SUBSTEPS - 1) / PHYSICS_HZ
# A contact time constant below two physics steps is unstable (MuJoCo's own guidance).
SOLREF_MIN_S = 2.0 / PHYSICS_HZ


def _range(lo: float, hi: float):
    """Check: a pair (a, b) with lo <= a <= b <= hi."""
    inside = number_in(lo, hi)
    return lambda x: isinstance(x, tuple) and len(x) == 2 and inside(x[0]) and inside(x[1]) and x[0] <= x[1]


def _valid(lo: float, hi: float) -> str:
    return f"[a, b] with {lo:g} <= a <= b <= {hi:g}"


def _probability(x) -> bool:
    return isinstance(x, bool) or (finite_number(x) and 0 <= x <= 1)


@dataclass(frozen=True)
class DeploymentConfig:
    # Ranges [a, b] are drawn uniformly once per episode and robot; per joint (or link) where the
    # quantity has one value per joint (or link).  The defaults are the nominal model.
    latency_ms: tuple[float, float] = field((0.0, 0.0), "action latency, ms: the new joint targets reach the PD this "
                                            "long into the policy step (whole physics steps of 1 ms)",
                                            _range(0.0, LATENCY_MAX_MS), _valid(0.0, LATENCY_MAX_MS))
    whole_step_delay: float = field(0.0, "probability that an episode's actions reach the PD one whole policy step "
                                    "(40 ms) late, on top of the latency (true: every episode)", _probability,
                                    "a probability in [0, 1] or true/false")
    friction_range: tuple[float, float] | None = field(None, "floor friction coefficient (None: the task's friction)",
                                                       lambda x: x is None or _range(1e-3, 10.0)(x),
                                                       "None or " + _valid(1e-3, 10.0))
    joint_damping_add: tuple[float, float] = field((0.0, 0.0), "joint damping added to each joint's, N m s/rad",
                                                   _range(0.0, 5.0), _valid(0.0, 5.0))
    joint_frictionloss_scale: tuple[float, float] = field((1.0, 1.0), "x each joint's dry friction (0.1 N m nominal)",
                                                          _range(0.0, 10.0), _valid(0.0, 10.0))
    armature_add: tuple[float, float] = field((0.0, 0.0), "rotor inertia added to each joint's armature, kg m^2",
                                              _range(0.0, 0.1), _valid(0.0, 0.1))
    link_mass_scale: tuple[float, float] = field((1.0, 1.0), "x each link's mass (and inertia)", _range(0.1, 10.0),
                                                 _valid(0.1, 10.0))
    trunk_com_offset_m: tuple[float, float] = field((0.0, 0.0), "the trunk's centre of mass moved by this much, m, "
                                                    "in a uniformly random horizontal direction", _range(0.0, 0.1),
                                                    _valid(0.0, 0.1))
    kp_scale: tuple[float, float] = field((1.0, 1.0), "x each PD's proportional gain (60 N m/rad nominal)",
                                          _range(0.1, 10.0), _valid(0.1, 10.0))
    kd_scale: tuple[float, float] = field((1.0, 1.0), "x each PD's derivative gain (1.5 N m s/rad nominal)",
                                          _range(0.0, 10.0), _valid(0.0, 10.0))
    torque_limit_scale: tuple[float, float] = field((1.0, 1.0), "x each motor's torque limit (33.5 N m nominal)",
                                                    _range(0.1, 10.0), _valid(0.1, 10.0))
    default_pose_offset_rad: tuple[float, float] = field((0.0, 0.0), "a calibration error: each PD holds its target "
                                                         "plus an offset drawn from [a, b] rad", _range(-0.3, 0.3),
                                                         _valid(-0.3, 0.3))
    contact_solref_s: tuple[float, float] | None = field(None, "every contact's time constant (geom solref), s; "
                                                         "larger is softer (None: the model's 0.02 s)",
                                                         lambda x: x is None or _range(SOLREF_MIN_S, 1.0)(x),
                                                         "None or " + _valid(SOLREF_MIN_S, 1.0))

    def __post_init__(self):
        validate(self)

    @property
    def nominal(self) -> bool:
        """Whether nothing is drawn: the simulation is the nominal one, unchanged."""
        return self == DeploymentConfig()

    @property
    def delays_actions(self) -> bool:
        return self.latency_ms != (0.0, 0.0) or bool(self.whole_step_delay)

    @property
    def varies_model(self) -> bool:
        model_fields = {f.name for f in dataclasses.fields(self)} - {"latency_ms", "whole_step_delay", "friction_range"}
        return any(getattr(self, name) != getattr(NOMINAL, name) for name in model_fields)


NOMINAL = DeploymentConfig()
# Every condition at once, at least at the magnitudes that broke the shipped policies (issue 36) and those
# the peers train with: MuJoCo Playground's Go1 draws floor friction 0.4-1.0, joint friction x0.9-1.1,
# link masses x0.9-1.1, default joint angles +-0.05 rad; the A1's loop takes 5-20 ms.
DEPLOY = DeploymentConfig(
    latency_ms=(0.0, 20.0), whole_step_delay=0.5, friction_range=(0.4, 1.25), joint_damping_add=(0.0, 0.5),
    joint_frictionloss_scale=(0.9, 1.1), armature_add=(0.0, 0.01), link_mass_scale=(0.9, 1.1),
    trunk_com_offset_m=(0.0, 0.03), kp_scale=(0.8, 1.2), kd_scale=(0.8, 1.2), torque_limit_scale=(0.7, 1.0),
    default_pose_offset_rad=(-0.05, 0.05), contact_solref_s=(0.02, 0.04))
PRESETS = {"none": NOMINAL, "deploy": DEPLOY}


def deployment_config(spec) -> DeploymentConfig:
    """A DeploymentConfig from a preset name (PRESETS), a YAML file of its fields, a mapping of them or a config."""
    if spec is None:
        return NOMINAL
    if isinstance(spec, DeploymentConfig):
        return spec
    if isinstance(spec, dict):
        return build(DeploymentConfig, spec)
    if not isinstance(spec, str):
        raise SkillswitchError(f"deployment conditions must be a preset ({', '.join(PRESETS)}), a YAML file or a "
                               f"mapping of DeploymentConfig fields, got {spec!r}")
    if spec in PRESETS:
        return PRESETS[spec]
    if not Path(spec).is_file():
        raise SkillswitchError(f"deployment conditions {spec!r} are neither a preset ({', '.join(PRESETS)}) nor a "
                               "YAML file")
    return build(DeploymentConfig, load_yaml(spec))


def preset_name(config: DeploymentConfig) -> str:
    """The preset `config` is (PRESETS), else "custom": how a policy's metadata names its conditions."""
    return next((name for name, preset in PRESETS.items() if preset == config), "custom")


def deployment_changes(config: DeploymentConfig) -> dict:
    """The fields of `config` that differ from the nominal model, JSON-ready: what a result names."""
    from skillswitch.config import to_dict

    nominal = to_dict(NOMINAL)
    return {k: v for k, v in to_dict(config).items() if v != nominal[k]}


def latency_range(text: str) -> tuple[float, float]:
    """`--latency-ms A:B` (or one number A) as the latency_ms range, checked as the config checks it."""
    parts = text.split(":")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise SkillswitchError(f"latency must be A:B in ms, e.g. 0:20, got {text!r}")
    if not _range(0.0, LATENCY_MAX_MS)(values):
        raise SkillswitchError(f"latency {text!r} is out of range; valid: A:B with 0 <= A <= B <= {LATENCY_MAX_MS:g} ms")
    return values


def deployment_field():
    """The `deployment` field of both task configs (TaskConfig, GoalConfig); `resolved` makes its value a config."""
    return field(NOMINAL, "deployment conditions drawn per episode (tasks.deployment): a preset (" + ", ".join(PRESETS)
                 + "), a YAML file or a mapping of DeploymentConfig fields; none: the nominal model",
                 lambda x: isinstance(x, DeploymentConfig), "a preset (" + ", ".join(PRESETS) + "), a YAML file or a "
                 "mapping of DeploymentConfig fields")


def resolved(task_config) -> None:
    """In a task config's __post_init__: its `deployment` (a preset name, file or mapping) as a DeploymentConfig."""
    object.__setattr__(task_config, "deployment", deployment_config(task_config.deployment))


class DeploymentConditions:
    """Each robot's deployment conditions, drawn at its episode's start and put into the simulation.

    `drawn` holds the latest draw of every robot: "latency_steps" (N,) physics steps, "late"
    (N,) bool, "friction" (N,) and the `Variation` fields as (N, ...) arrays."""

    def __init__(self, config: DeploymentConfig, sim, rng: np.random.Generator):
        self.config = config
        self.sim = sim
        # a stream of its own: spawning leaves the task's rng, and so its episodes, as they were
        self.rng = rng.spawn(1)[0]
        self.variation = ModelVariation(sim.models[0]) if config.varies_model else None
        n, links = sim.num, (self.variation.links if self.variation else 0)
        self.drawn = {"latency_steps": np.zeros(n, dtype=np.int64), "late": np.zeros(n, dtype=bool),
                      "friction": sim.friction()}
        shapes = {"damping_add": NUM_JOINTS, "frictionloss_scale": NUM_JOINTS, "armature_add": NUM_JOINTS,
                  "mass_scale": links, "com_offset": 3, "kp_scale": NUM_JOINTS, "kd_scale": NUM_JOINTS,
                  "torque_scale": NUM_JOINTS, "pose_offset": NUM_JOINTS}
        if self.variation is not None:
            for name, size in shapes.items():
                self.drawn[name] = np.full((n, size), Variation._field_defaults[name], dtype=float)
            self.drawn["solref_timeconst"] = np.full(n, np.nan)

    def reset(self, idx: np.ndarray) -> None:
        """Draw the conditions of robots `idx`, whose episodes start, and apply them."""
        c, rng, k = self.config, self.rng, len(idx)
        d = self.drawn
        if c.delays_actions:
            d["latency_steps"][idx] = rng.integers(round(c.latency_ms[0] * PHYSICS_HZ / 1000),
                                                   round(c.latency_ms[1] * PHYSICS_HZ / 1000), endpoint=True, size=k)
            d["late"][idx] = rng.uniform(size=k) < float(c.whole_step_delay)
            self.sim.set_action_delay(idx, d["latency_steps"][idx], d["late"][idx])
        if c.friction_range is not None:
            d["friction"][idx] = rng.uniform(*c.friction_range, size=k)
            self.sim.set_friction(idx, d["friction"][idx])
        if self.variation is not None:
            self._draw_model(idx)
            for i in idx:
                self.variation.apply(self.sim.models[i], self.variation_of(i))

    def _draw_model(self, idx: np.ndarray) -> None:
        c, rng, d, k = self.config, self.rng, self.drawn, len(idx)
        for name, bounds in (("damping_add", c.joint_damping_add), ("frictionloss_scale", c.joint_frictionloss_scale),
                             ("armature_add", c.armature_add), ("mass_scale", c.link_mass_scale),
                             ("kp_scale", c.kp_scale), ("kd_scale", c.kd_scale),
                             ("torque_scale", c.torque_limit_scale), ("pose_offset", c.default_pose_offset_rad)):
            d[name][idx] = rng.uniform(*bounds, size=(k, d[name].shape[1]))
        angle = rng.uniform(-np.pi, np.pi, size=k)
        shift = rng.uniform(*c.trunk_com_offset_m, size=k)
        d["com_offset"][idx] = np.stack((shift * np.cos(angle), shift * np.sin(angle), np.zeros(k)), axis=1)
        if c.contact_solref_s is not None:
            d["solref_timeconst"][idx] = rng.uniform(*c.contact_solref_s, size=k)

    def variation_of(self, i: int) -> Variation:
        """Robot i's model as drawn, relative to the nominal."""
        d = self.drawn
        solref = float(d["solref_timeconst"][i])
        return Variation(**{name: d[name][i] for name in Variation._fields if name != "solref_timeconst"},
                         solref_timeconst=None if math.isnan(solref) else solref)


def deployment_conditions(config: DeploymentConfig, sim, rng: np.random.Generator) -> DeploymentConditions | None:
    """The task cores' `DeploymentConditions`, or None for the nominal model: nothing is drawn nor applied, so
    the simulation and the task's random stream are today's."""
    return None if config.nominal else DeploymentConditions(config, sim, rng)


__all__ = ["DEPLOY", "NOMINAL", "PRESETS", "DeploymentConditions", "DeploymentConfig", "deployment_conditions",
           "deployment_changes", "deployment_config", "deployment_field", "latency_range", "preset_name", "resolved"]
