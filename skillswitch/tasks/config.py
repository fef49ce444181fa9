"""The single-skill task config, with each reference value's source.

The paper's tables fix the reward terms and weights; the references they do
not give are chosen here, each with a comment saying where the number comes
from.  Every field can be overridden by keyword in `skillswitch.make` or in a
YAML file.
"""
from __future__ import annotations

from dataclasses import dataclass

from skillswitch.config import (PUSH_FORCE_MAX_N, boolean, field, integer, interval, non_negative, number_in, positive,
                                positive_triple, validate)
from skillswitch.errors import SkillswitchError
from skillswitch.gaits import PATTERNS
from skillswitch.tasks.deployment import DeploymentConfig, deployment_field, resolved
from skillswitch.tasks.sensors import check_sensing, sensing_field
from skillswitch.rewards import ALPHA_FOOT_PLACEMENT, ALPHA_VELOCITY, GAIT_WEIGHTS, RECOVERY_WEIGHTS, TERM_NAMES


def _is_range(x) -> bool:
    return x is None or (isinstance(x, tuple) and len(x) == 2 and 0 < x[0] <= x[1])


def _is_rbf_alpha(x) -> bool:
    return isinstance(x, (int, float)) and x < 0


def _is_weights(x) -> bool:
    return isinstance(x, dict) and set(x) == set(TERM_NAMES) and all(non_negative(v) for v in x.values())


TASK_NAMES = ("recovery", "trot", "pace", "bound", "gallop")


@dataclass(frozen=True)
class TaskConfig:
    name: str = field("trot", "task name", lambda x: x in TASK_NAMES, "one of " + ", ".join(TASK_NAMES))
    gait: str | None = field("trot", "reference contact pattern (None for recovery)",
                             lambda x: x is None or x in PATTERNS, "None or one of " + ", ".join(PATTERNS))
    # Stride periods of 0.35-0.5 s are usual for a ~12 kg robot; 0.4 s is 10 policy steps.
    gait_period: float = field(0.4, "stride period of the phase clock, s", positive, "> 0")
    gait_duty: float | None = field(None, "duty factor override (None: the pattern's own)",
                                    lambda x: x is None or (positive(x) and x < 1), "None or in (0, 1)")
    random_initial_phase: bool = field(True, "start each episode at a random clock phase", boolean, "true/false")
    episode_steps: int = field(250, "policy steps per episode (250 = 10 s at 25 Hz)",
                               integer(1), "integer >= 1")
    reset: str = field("standing", "initial state: standing (nominal pose + noise) or fallen (dropped, random pose)",
                       lambda x: x in ("standing", "fallen"), "standing or fallen")
    reset_joint_noise: float = field(0.05, "standing reset: uniform joint noise, rad", non_negative, ">= 0")
    drop_height: float = field(0.5, "fallen reset: drop height of the trunk, m", positive, "> 0")
    settle_s: float = field(1.0, "fallen reset: time the dropped robot is left to land, s", positive, "> 0")
    terminate_on_fall: bool = field(True, "end the episode when the robot falls", boolean, "true/false")
    # A fall: any non-foot part on the floor, or the trunk tilted past this angle.
    fall_tilt_deg: float = field(60.0, "tilt beyond which the robot counts as fallen, deg", lambda x: positive(x) and x <= 180, "in (0, 180]")
    friction: float = field(1.0, "floor friction coefficient", positive, "> 0")
    friction_range: tuple[float, float] | None = field(None, "if set, floor friction drawn uniformly per episode from [lo, hi]", _is_range, "None or [lo, hi] with 0 < lo <= hi")
    payload_range: tuple[float, float] | None = field(None, "if set, a trunk payload drawn uniformly per episode from [lo, hi] kg (lo may be negative)",
                                                      lambda x: x is None or (isinstance(x, tuple) and len(x) == 2 and x[0] <= x[1]), "None or [lo, hi] with lo <= hi")
    push_force: float = field(0.0, "random horizontal pushes on the trunk, N (0: none)",
                              number_in(0.0, PUSH_FORCE_MAX_N), interval(0.0, PUSH_FORCE_MAX_N))
    push_duration_s: float = field(0.1, "duration of each push, s", positive, "> 0")
    push_interval_s: float = field(2.0, "mean time between pushes, s (drawn uniformly in [0.5, 1.5] x)", positive, "> 0")
    # Desired joint position = nominal pose + action_scale * action (per leg: abduction, hip, knee);
    # MuJoCo clamps it to the joint range.  Offsets around the nominal pose keep early SAC
    # exploration near a standing posture (constrained action spaces learn fast).
    # One scale for every skill: the multi-skill policy composes the experts' Gaussians in one
    # action space, which only means something if an action means the same joint target to all.
    # Wide enough for recovery: the knee spans its whole range, the hip -0.3..2.1 rad.
    action_scale: tuple[float, float, float] = field((0.6, 1.2, 0.9), "per-leg action scale (abduction, hip, knee), rad", positive_triple, "three values > 0")
    # Trunk height the nominal pose settles at under the PD (`skillswitch info`: standing_height_m).
    base_height_target: float = field(0.25, "reference trunk height, m", positive, "> 0")
    # Foot sphere centre 8 cm up = 6 cm of clearance, a usual A1 swing height.
    foot_swing_height: float = field(0.08, "reference swing height of the foot centre, m", positive, "> 0")
    # Trot/pace 0.8 m/s: the middle of the range the skills issue sets; bound 1.4 m/s, in the
    # lower half of its 1.2-2.0 range, leaves torque headroom at the 33.5 N m limit.
    target_speed: float | None = field(0.8, "forward speed target, m/s (None: maximise v_x^2, the gallop case)",
                                       lambda x: x is None or non_negative(x), "None or >= 0")
    # Table 1's -18.42 pays almost nothing beyond 0.5 m/s of error, so a policy that
    # stands still sees no slope towards a 0.8 m/s (let alone 1.6 m/s) target; a
    # wider kernel and the speed curriculum below give it one.
    velocity_alpha: float = field(ALPHA_VELOCITY, "RBF coefficient of the velocity-tracking term (Table 1: -18.42)",
                                  _is_rbf_alpha, "< 0")
    # Table 1's -51.16 over the four feet's summed squared error pays nothing to a recovery that
    # sits with its feet 0.1-0.2 m off their standing positions, so it never learns to stand up
    # straight from there; a wider kernel gives that pose a slope.  In the base frame a robot on
    # its back can hold its feet in the standing pose, so a wide kernel is paid only upright.
    foot_placement_alpha: float = field(ALPHA_FOOT_PLACEMENT, "RBF coefficient of the foot-placement term "
                                                              "(Table 1: -51.16)",
                                        _is_rbf_alpha, "< 0")
    foot_placement_upright: bool = field(False, "recovery's foot-placement term paid in proportion to how upright "
                                                "the trunk is (its up axis against the world's, clipped at 0)",
                                         boolean, "true/false")
    # The target leads what the robot already does: a fixed ramp outruns a policy that learns
    # slower than planned (bound: target 1.4 m/s at 0.3 m/s, where the kernel pays ~0 again).
    speed_curriculum_lead: float = field(0.0, "if > 0: training starts the speed target at speed_curriculum_start and "
                                              "after each epoch sets it to that epoch's mean forward speed plus this "
                                              "lead, m/s, never lowering it, up to target_speed (0: no curriculum)",
                                         non_negative, ">= 0")
    speed_curriculum_start: float = field(0.0, "speed target at the start of the curriculum, m/s", non_negative, ">= 0")
    # The paper's experts only run straight, and a gating network that can only reweight them
    # cannot make the composite turn towards a goal behind it.  With a range set, each episode
    # draws a turn rate the expert observes (last observation entry) and the yaw-rate term
    # tracks; the velocity target is then in the heading frame.
    yaw_rate_command_range: tuple[float, float] | None = field(
        None, "if set, a commanded yaw rate drawn per episode from [lo, hi] rad/s, observed and tracked (None: hold the heading)",
        lambda x: x is None or (isinstance(x, tuple) and len(x) == 2 and -3.0 <= x[0] <= x[1] <= 3.0),
        "None or [lo, hi] with -3 <= lo <= hi <= 3")
    # A trot that always runs at target_speed cannot reach a goal inside its turning circle
    # (docs/experiments.md, "goals by bearing"); with a range set, each episode draws a forward
    # speed the expert observes (after the yaw-rate command) and the velocity term tracks, so the
    # goal task can slow it down and turn it on the spot.
    speed_command_range: tuple[float, float] | None = field(
        None, "if set, a commanded forward speed drawn per episode from [lo, hi] m/s, observed and tracked "
        "(None: always target_speed)",
        lambda x: x is None or (isinstance(x, tuple) and len(x) == 2 and 0.0 <= x[0] <= x[1] <= 4.0),
        "None or [lo, hi] with 0 <= lo <= hi <= 4")
    # The action-rate term depends on the previous action: observing it makes that reward
    # a function of what the actor and critics see.
    observe_previous_action: bool = field(
        False, "append the previous policy action (12) to the observation, after the commands", boolean, "true/false")
    # The all-four contact term pays only steps where every foot matches the pattern; from the
    # clock's (sin, cos) the actor must learn each foot's stance window, a step function of the
    # phase, itself (docs/experiments.md, "the gallop's lopsided seeds").
    observe_desired_contact: bool = field(
        False, "observe the gait pattern's feet down at the clock's phase (4: 1 down, 0 up), after the clock",
        boolean, "true/false")
    # About the A1's physical top speed.
    speed_cap: float = field(4.0, "cap on the speed in v^2 rewards, m/s", positive, "> 0")
    per_foot_contact_reward: bool = field(False, "reference contact reward as the fraction of matching feet (default: all four must match, Table 1)",
                                          boolean, "true/false")
    weights: dict = field(dict(GAIT_WEIGHTS), "reward weights by term (Table 2)", _is_weights, "a weight >= 0 for each of " + ", ".join(TERM_NAMES))
    deployment: DeploymentConfig = deployment_field()
    sensor_noise: str = sensing_field("sensor_noise")
    velocity: str = sensing_field("velocity")
    estimator: str | None = sensing_field("estimator")

    def __post_init__(self):
        resolved(self)
        validate(self)
        check_sensing(self)
        d = self.deployment
        if self.friction_range is not None and d.friction_range is not None:
            raise SkillswitchError("friction_range and deployment.friction_range both draw the floor's friction; set one")
        if self.payload_range is not None and d.link_mass_scale != (1.0, 1.0):
            raise SkillswitchError("payload_range and deployment.link_mass_scale both set the trunk's mass; set one")
        if (self.gait is None) != (self.name == "recovery"):
            raise SkillswitchError(f"task {self.name!r} needs {'no gait' if self.name == 'recovery' else 'a gait'}, got gait={self.gait!r}")
        if self.observe_desired_contact and self.name == "recovery":
            raise SkillswitchError("observe_desired_contact is for the gaits; recovery has no contact pattern")
        if self.yaw_rate_command_range is not None and self.name == "recovery":
            raise SkillswitchError("yaw_rate_command_range is for the gaits; recovery has no turn command")
        if self.speed_command_range is not None and (self.name == "recovery" or self.target_speed is None
                                                     or self.speed_curriculum_lead):
            raise SkillswitchError("speed_command_range is for a gait that tracks a target_speed, without a speed curriculum")
        if self.speed_command_range is not None and not (
                self.speed_command_range[0] <= self.target_speed <= self.speed_command_range[1]):
            raise SkillswitchError(f"target_speed {self.target_speed} (the evaluation's command) lies outside "
                                   f"speed_command_range {list(self.speed_command_range)}")
        if self.speed_curriculum_lead and self.target_speed is None:
            raise SkillswitchError("speed_curriculum_lead needs a target_speed (the gallop maximises speed instead)")

    @property
    def speed_curriculum(self) -> bool:
        return bool(self.speed_curriculum_lead) and self.target_speed is not None

    def next_speed_target(self, current: float, measured_speed: float) -> float:
        """The curriculum's target after an epoch at `measured_speed` with target `current`."""
        return min(self.target_speed, max(current, measured_speed + self.speed_curriculum_lead))



_RECOVERY = dict(
    name="recovery", gait=None, reset="fallen", terminate_on_fall=False, target_speed=0.0,
    weights=dict(RECOVERY_WEIGHTS),
)
TASK_DEFAULTS: dict[str, dict] = {
    "recovery": _RECOVERY,
    "trot": dict(name="trot", gait="trot", target_speed=0.8),
    "pace": dict(name="pace", gait="pace", target_speed=0.8),
    "bound": dict(name="bound", gait="bound", target_speed=1.4),
    # gallop: stride 0.36 s, faster than the trot's, within the usual 0.35-0.5 s
    "gallop": dict(name="gallop", gait="gallop", target_speed=None, gait_period=0.36),
}


def task_config(name: str, /, **overrides) -> TaskConfig:
    """The default config of task `name` with `overrides` applied and validated."""
    from skillswitch.config import build

    if name not in TASK_DEFAULTS:
        raise SkillswitchError(f"unknown task {name!r}; valid tasks: {', '.join(TASK_NAMES)}, goal")
    if "name" in overrides and overrides["name"] != name:
        raise SkillswitchError(f"override name={overrides['name']!r} contradicts task {name!r}")
    defaults = TaskConfig(**TASK_DEFAULTS[name])
    if "weights" in overrides and isinstance(overrides["weights"], dict):
        unknown = sorted(set(overrides["weights"]) - set(TERM_NAMES))
        if unknown:
            raise SkillswitchError(f"unknown reward term(s) {', '.join(map(repr, unknown))}; valid terms: {', '.join(TERM_NAMES)}")
        overrides = {**overrides, "weights": {**defaults.weights, **overrides["weights"]}}
    return build(TaskConfig, overrides, base=defaults)


__all__ = ["TASK_DEFAULTS", "TASK_NAMES", "TaskConfig", "task_config"]
