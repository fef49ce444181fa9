"""The multi-skill goal task: reach one fixed goal per episode, any gait, getting up after falls.

Goal: d_g ~ U(0, 15) m, theta_g ~ U(-180, 180) deg from the start, fixed for the
episode.  Episodes last 10 s; falls do not end them.

Observation (one flat vector, sliced by the composite policy):
  [0:21]   the shared state of every expert (gravity, angular velocity, heading
           velocity, joint positions; see `skillswitch.tasks.skills.observe`)
  [21:23]  the goal relative to the trunk in the heading frame, divided by the
           goal distance range (15 m): the gating network sees [0:23]
  [23:31]  (sin, cos) of the phase clock of each periodic expert, in
           PERIODIC_EXPERTS order: expert k sees [0:21] + its two clock entries
  [.. +4]  for each periodic expert that observes its pattern's feet down
           (`desired_contact_experts`), in PERIODIC_EXPERTS order: that pattern at
           its clock's phase, which it sees after its clock entries
  [..]     only if some experts turn (`turning_experts`, trained with a yaw-rate
           command) without a speed command: the turn command clip(turn_gain * goal
           bearing, +-turn_rate_max), which those experts see after their clock entries
  [.. +2]  only if some experts take a speed command (`speed_commanded_experts`): their
           turn command, clipped to +-speed_turn_rate_max instead, and the forward speed
           command speed_command_max * max(cos(goal bearing), 0): 0 with the goal abeam or
           behind, so they turn on the spot
  [.. +12] only if some experts observe their previous action
           (`previous_action_experts`): the composite's previous action
  [.. +2]  only with `observe_thresholds`: this robot's switch distances
           (x1, x2) / 15 m, last; the gating network sees them after [0:23]

Reward: r = 0.6 r_g + 0.2 r_f + 0.2 r_e.  r_g is the goal tracking term
(`rewards.goal_tracking`); r_f the reference contact match with the pattern
chosen by the distance to the goal d: trot if d < x1, bound if x1 <= d < x2,
gallop otherwise, each on its own expert's clock (with `stand_at_goal_m`, all
four feet down within that distance of the goal; with `gallop_heading_deg`, the
bound for a far goal further off the heading); r_e the remaining Table 1
terms with the gait weights (velocity, yaw rate and contact excluded: speed and
heading are the goal's business, contact is r_f), renormalised to sum to one.
Each transition's components (r_g, r_e, the match under each of trot, bound,
gallop and standing, and whether the robot went down this step) and d are
returned, so a reward for other thresholds is a cheap relabelling (`relabel`),
which is what CMA-ES scores candidates with.  With `fall_penalty`, each fall
(the step the robot goes down) costs that much on top.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from skillswitch import rewards
from skillswitch.config import (PUSH_FORCE_MAX_N, boolean, build, field, integer, interval, non_negative, number_in, positive,
                                positive_triple, validate)
from skillswitch.errors import SkillswitchError
from skillswitch.gaits import PhaseClock, pattern, phase_features
from skillswitch.robot.constants import NUM_JOINTS
from skillswitch.sim.physics import A1Batch, RobotState
from skillswitch.tasks.config import TASK_DEFAULTS, TaskConfig
from skillswitch.tasks.deployment import DeploymentConfig, deployment_conditions, deployment_field, resolved
from skillswitch.tasks.sensors import check_sensing, sensing_field
from skillswitch.tasks.pushes import RandomPushes
from skillswitch.tasks.layout import STATE_BLOCKS, ObservationLayout, write_state
from skillswitch.tasks.falls import FallCounter, is_fallen, on_its_feet
from skillswitch.tasks.skills import DT, count_step, joint_targets

EXPERTS = ("recovery", "trot", "pace", "bound", "gallop")
PERIODIC_EXPERTS = EXPERTS[1:]
SWITCH_PATTERNS = ("trot", "bound", "gallop")   # near, mid, far
# GoalConfig's fields that the experts' policy files set (`policies.multiskill.expert_features`)
EXPERT_FEATURES = ("turning_experts", "speed_commanded_experts", "previous_action_experts", "desired_contact_experts")
COMPONENTS = ("r_g", "r_e", "match_trot", "match_bound", "match_gallop", "match_stand", "fell")
FALL_TILT_DEG = TaskConfig().fall_tilt_deg  # a fall means what it means in the single-skill tasks
R_E_TERMS = ("orientation", "height", "torque", "joint_velocity", "body_contact", "foot_placement", "swing_stance")
# the terms of `GoalTask.rest_terms`: r_e's and the foot-contact term, in the order r_e sums them in
REST_TERMS = ("orientation", "height", "torque", "joint_velocity", "swing_stance", "body_contact", "foot_contact",
              "foot_placement")


def _is_rest_weights(x) -> bool:
    return (isinstance(x, dict) and set(x) == set(R_E_TERMS) and all(non_negative(v) for v in x.values())
            and sum(x.values()) > 0)


def _default_clocks() -> dict:
    """Each periodic expert's clock as its single-skill task defines it."""
    out = {}
    for name in PERIODIC_EXPERTS:
        c = TaskConfig(**TASK_DEFAULTS[name])
        out[name] = {"pattern": c.gait, "period": c.gait_period, "duty": pattern(c.gait, c.gait_duty).duty}
    return out


def _is_clocks(x) -> bool:
    return (isinstance(x, dict) and set(x) == set(PERIODIC_EXPERTS)
            and all(isinstance(v, dict) and positive(v.get("period")) and 0 < v.get("duty", 0) < 1 for v in x.values()))


@dataclass(frozen=True)
class GoalConfig:
    goal_distance_max: float = field(15.0, "goals are drawn at d ~ U(0, this) m", positive, "> 0")
    goal_angle_max_deg: float = field(180.0, "goals are drawn at theta ~ U(-this, this) deg", lambda x: positive(x) and x <= 180, "in (0, 180]")
    x1: float = field(2.0, "trot -> bound switch distance, m (CMA-ES moves it)", non_negative, ">= 0")
    x2: float = field(5.0, "bound -> gallop switch distance, m (CMA-ES moves it)", non_negative, ">= 0")
    episode_steps: int = field(250, "policy steps per episode (250 = 10 s)", integer(1), "integer >= 1")
    fallen_start_prob: float = field(0.2, "fraction of episodes that start fallen (exercises recovery)", lambda x: non_negative(x) and x <= 1, "in [0, 1]")
    # d ~ U(0, 15) m puts a goal within 1 m of the start in one episode of 15, most of them reached by the
    # first steps; a composite trained on it alone stood 0.6 m short of goals beside it, the recovery
    # expert leading (docs/experiments.md, "near goals and turning on the spot")
    near_goal_fraction: float = field(
        0.0, "fraction of training episodes whose goal is drawn at d ~ U(0, near_goal_distance_m) instead; "
        "evaluations and the switch search draw every goal from U(0, goal_distance_max)",
        lambda x: non_negative(x) and x <= 1, "in [0, 1]")
    near_goal_distance_m: float = field(2.0, "the farthest goal of a near_goal_fraction episode, m", positive, "> 0")
    reset_joint_noise: float = field(0.05, "standing reset: uniform joint noise, rad", non_negative, ">= 0")
    friction: float = field(1.0, "floor friction coefficient", positive, "> 0")
    push_force: float = field(0.0, "random horizontal pushes on the trunk, N (0: none), as in the single-skill tasks",
                              number_in(0.0, PUSH_FORCE_MAX_N), interval(0.0, PUSH_FORCE_MAX_N))
    push_duration_s: float = field(0.1, "duration of each push, s", positive, "> 0")
    push_interval_s: float = field(2.0, "mean time between pushes, s (drawn uniformly in [0.5, 1.5] x)", positive, "> 0")
    base_height_target: float = field(0.25, "reference trunk height, m (as the single skills)", positive, "> 0")
    foot_swing_height: float = field(0.08, "reference swing height of the foot centre, m", positive, "> 0")
    speed_cap: float = field(4.0, "cap on the speed towards the goal in r_vg, m/s", positive, "> 0")
    # The paper's raw r_g (up to 8 + 4 cap^2 + 4 a step) drowns the contact term (at most 1), so
    # r_f cannot choose the gait (docs/design.md, "goal reward scale").
    normalized_goal_reward: bool = field(
        False, "scale r_g to [0, 1] (r_vg by 1 / speed_cap^goal_speed_power, the sum by 1 / 16) so the reference contact "
        "term can choose the gait; false: the paper's raw r_g", boolean, "true/false")
    # Normalized, the paper's v^2 / cap^2 pays a standing robot almost what it pays a trot, and a
    # composite on the pipeline's experts learned to stand far from its goals (docs/experiments.md).
    goal_speed_power: float = field(
        2.0, "r_vg = v^p, v the speed towards the goal clipped to [0, speed_cap] (normalized: / speed_cap^p); "
        "2: the paper's v^2, 1: linear in speed", number_in(1.0, 2.0), interval(1.0, 2.0))
    # The paper asks for the trot pattern on the goal too, which a trot trained to run at 0.8 m/s
    # can only honour by circling it (docs/design.md, "standing on the goal").
    stand_at_goal_m: float = field(
        0.0, "within this distance of the goal r_f asks for all four feet down (standing) instead of the near "
        "band's trot; 0: the paper's trot up to the goal", non_negative, ">= 0")
    # Nothing in the paper's r makes a fall cost more than the steps it loses: body contact is
    # 0.034 of r_e's weight (docs/design.md, "fall cost").
    fall_penalty: float = field(
        0.0, "subtracted from r at each fall, the step the trunk, a hip or a thigh reaches the floor or the trunk "
        "tilts past the fall angle; 0: the paper's reward", non_negative, ">= 0")
    # Without it the gating network cannot know where the switches are: a CMA-ES candidate's
    # thresholds reach its policy only through K updates on its relabelled reward, too few to
    # change its episodes (docs/design.md, "thresholds observed").
    observe_thresholds: bool = field(
        False, "the gating network observes each robot's switch distances (x1, x2), so it follows the thresholds "
        "it is given: in training each episode draws its own from the CMA-ES search distribution, and a "
        "candidate is scored with its own; false: the paper's gating, blind to them", boolean, "true/false")
    # The gallop hardly turns (0.04 rad/s at a 1 rad/s turn command; the bound 0.72, the trot 0.87),
    # and the paper's r_f pays its pattern in the far band whichever way the robot runs, so a
    # galloping composite runs away from goals behind it.
    gallop_heading_deg: float = field(
        180.0, "the far band asks for the gallop only while the goal lies within this angle of the heading, "
        "beyond it for the bound, which turns; 180: the paper's gallop whichever way the goal lies",
        lambda x: 0 < x <= 180, "in (0, 180]")
    # A trot that turns on the spot (a speed-commanded expert, slowed to 0 with the goal abeam or
    # behind) turns round faster than the bound or the gallop can while running.
    turn_heading_deg: float = field(
        180.0, "every band asks for the trot (the near band's pattern) while the goal lies further than this "
        "angle off the heading, so the composite turns round on the trot; 180: never", lambda x: 0 < x <= 180,
        "in (0, 180]")
    weight_goal: float = field(0.6, "weight of r_g", non_negative, ">= 0")
    weight_contact: float = field(0.2, "weight of r_f", non_negative, ">= 0")
    weight_rest: float = field(0.2, "weight of r_e", non_negative, ">= 0")
    # The paper's r_e: Table 2's gait row over the terms that do not track a gait or a speed.
    rest_weights: dict = field({t: rewards.GAIT_WEIGHTS[t] for t in R_E_TERMS},
                               "r_e's weight of each term (scaled to sum to 1): " + ", ".join(R_E_TERMS), _is_rest_weights,
                               "a weight >= 0 for each of " + ", ".join(R_E_TERMS) + ", not all 0")
    action_scale: tuple[float, float, float] = field((0.6, 1.2, 0.9), "per-leg action scale; must equal the experts'",
                                                      positive_triple, "three values > 0")
    turning_experts: tuple[str, ...] = field((), "periodic experts trained with a yaw-rate command (from their policy files)",
                                              lambda x: isinstance(x, tuple) and set(x) <= set(PERIODIC_EXPERTS),
                                              "names among " + ", ".join(PERIODIC_EXPERTS))
    speed_commanded_experts: tuple[str, ...] = field(
        (), "periodic experts trained with a forward-speed command (from their policy files)",
        lambda x: isinstance(x, tuple) and set(x) <= set(PERIODIC_EXPERTS), "names among " + ", ".join(PERIODIC_EXPERTS))
    previous_action_experts: tuple[str, ...] = field(
        (), "experts trained observing their previous action (from their policy files)",
        lambda x: isinstance(x, tuple) and set(x) <= set(EXPERTS), "names among " + ", ".join(EXPERTS))
    desired_contact_experts: tuple[str, ...] = field(
        (), "periodic experts trained observing their pattern's feet down (from their policy files)",
        lambda x: isinstance(x, tuple) and set(x) <= set(PERIODIC_EXPERTS), "names among " + ", ".join(PERIODIC_EXPERTS))
    # A proportional heading controller: the gating network picks the gait, the turn command
    # points the turning experts at the goal (at most 1 rad/s).  The experts turn at a fraction
    # of their command (trot +0.42 rad/s at 0.5), so the gain saturates the command from 0.25 rad
    # of bearing on.  `skillswitch eval switching --turn-gain G` at gains 1 / 2 / 4: the gallop
    # alone reached goals within 45 deg 0.30 / 0.50 / 0.75 of the time, pace near and mid with
    # gallop far 0.70 / 0.85 / 0.85 (20 episodes each).
    turn_gain: float = field(4.0, "turn command per radian of goal bearing, 1/s", positive, "> 0")
    turn_rate_max: float = field(1.0, "largest turn command, rad/s (keep within the experts' trained range)", positive, "> 0")
    # A trot at one speed laps a near goal abeam on its turning circle (docs/experiments.md, "goals
    # by bearing"); slowed with the cosine of the bearing it turns on the spot towards a goal abeam
    # or behind and runs at full speed only at a goal ahead.
    speed_command_max: float = field(0.8, "speed command with the goal straight ahead, m/s (keep within the "
                                          "speed-commanded experts' trained range)", positive, "> 0")
    speed_turn_rate_max: float = field(2.0, "largest turn command to the speed-commanded experts, rad/s (keep "
                                            "within their trained range)", positive, "> 0")
    clocks: dict = field(_default_clocks(), "phase clock of each periodic expert: pattern, period (s), duty", _is_clocks,
                         "a {pattern, period > 0, duty in (0, 1)} for each of " + ", ".join(PERIODIC_EXPERTS))
    deployment: DeploymentConfig = deployment_field()
    sensor_noise: str = sensing_field("sensor_noise")
    velocity: str = sensing_field("velocity")
    estimator: str | None = sensing_field("estimator")

    def __post_init__(self):
        resolved(self)
        validate(self)
        check_sensing(self)
        if not self.x1 < self.x2:
            raise SkillswitchError(f"GoalConfig needs x1 < x2, got x1={self.x1}, x2={self.x2}")
        if self.near_goal_fraction > 0 and self.near_goal_distance_m > self.goal_distance_max:
            raise SkillswitchError(f"GoalConfig.near_goal_distance_m = {self.near_goal_distance_m} lies beyond the "
                                   f"farthest goal (goal_distance_max = {self.goal_distance_max})")
        if self.x2 > self.goal_distance_max:
            raise SkillswitchError(f"GoalConfig.x2 = {self.x2} lies beyond the farthest goal (goal_distance_max = "
                                   f"{self.goal_distance_max}): the far band would never occur")

    @property
    def expert_features(self) -> dict[str, tuple[str, ...]]:
        """What the experts' policy files say the task must give them, by field (`goal_layout`'s arguments)."""
        return {name: getattr(self, name) for name in EXPERT_FEATURES}

    def task_distribution(self) -> GoalConfig:
        """This config with every goal drawn from U(0, goal_distance_max), the task's own distribution: what
        the switch search scores candidates on (near_goal_fraction is a training device)."""
        return replace(self, near_goal_fraction=0.0)

    @property
    def needs_bearing(self) -> bool:
        """Whether `relabel` needs each transition's goal bearing (the far band asks for the
        bound off the heading, or every band for the trot)."""
        return self.gallop_heading_deg < 180.0 or self.turn_heading_deg < 180.0


def goal_layout(turning_experts: tuple[str, ...] = (), previous_action_experts: tuple[str, ...] = (),
                observe_thresholds: bool = False, speed_commanded_experts: tuple[str, ...] = (),
                desired_contact_experts: tuple[str, ...] = ()) -> ObservationLayout:
    """The goal task's observation: the state, the goal in the heading frame / goal_distance_max,
    each periodic expert's clock, the pattern's feet down of each expert that observes them, the
    turn command if an expert turns without a speed command, the
    turn and speed commands of the speed-commanded experts, the previous action if any expert
    observes it, and the switch distances / goal_distance_max if the gating network observes
    them.  Each expert reads its own layout's blocks of it (`expert_blocks`)."""
    speed_turning = set(turning_experts) & set(speed_commanded_experts)
    return ObservationLayout(STATE_BLOCKS + (("goal_xy", 2),) + tuple((f"phase_{n}", 2) for n in PERIODIC_EXPERTS)
                             + tuple((f"desired_contact_{n}", 4) for n in PERIODIC_EXPERTS if n in desired_contact_experts)
                             + (("turn_command", 1),) * bool(set(turning_experts) - speed_turning)
                             + (("speed_turn_command", 1),) * bool(speed_turning)
                             + (("speed_command", 1),) * bool(speed_commanded_experts)
                             + (("previous_action", NUM_JOINTS),) * bool(previous_action_experts)
                             + (("switch_distances", 2),) * observe_thresholds)


def expert_blocks(name: str, own: ObservationLayout) -> tuple[str, ...]:
    """The goal-layout blocks that make up expert `name`'s own observation (`own`), in its order."""
    turn = "speed_turn_command" if "speed_command" in own.names else "turn_command"
    renamed = {"phase_sin_cos": f"phase_{name}", "desired_contact": f"desired_contact_{name}", "yaw_rate_command": turn}
    return tuple(renamed.get(block, block) for block in own.names)


# the goal block lies where it does in every goal layout
GOAL_OBS = goal_layout().slice("goal_xy")


def threshold_features(thresholds, goal_distance_max: float) -> np.ndarray:
    """What a gating network that observes its switch distances reads: (x1, x2) / goal_distance_max."""
    return np.asarray(thresholds, np.float32) / np.float32(goal_distance_max)


def goal_config(**overrides) -> GoalConfig:
    return build(GoalConfig, overrides)


BANDS = ("near", "mid", "far")    # d < x1, x1 <= d < x2, d >= x2: band_index's 0, 1, 2
GOAL_REACHED_M = 0.5              # the trunk within this of the goal: reached


def band_index(distance: np.ndarray, x1: float, x2: float) -> np.ndarray:
    """0 (near, d < x1), 1 (mid) or 2 (far, d >= x2): the index of the band's pattern in SWITCH_PATTERNS."""
    return np.where(distance < x1, 0, np.where(distance < x2, 1, 2))


def goal_bearing(obs: np.ndarray) -> np.ndarray:
    """The goal's direction off the heading, rad in [-pi, pi], from goal-task observations."""
    return np.arctan2(obs[..., GOAL_OBS.start + 1], obs[..., GOAL_OBS.start])


def pattern_free_reward(components: Mapping[str, np.ndarray], goal: GoalConfig) -> np.ndarray:
    """weight_goal r_g + weight_rest r_e - fall_penalty * fell: the reward `relabel` gives, less
    its contact-pattern term (which the thresholds define)."""
    r = goal.weight_goal * components["r_g"] + goal.weight_rest * components["r_e"]
    return r - goal.fall_penalty * components["fell"] if goal.fall_penalty > 0 else r


def relabel(components: Mapping[str, np.ndarray], distance: np.ndarray, x1, x2, goal: GoalConfig,
            bearing: np.ndarray | None = None) -> np.ndarray:
    """r = weight_goal r_g + weight_contact r_f + weight_rest r_e - fall_penalty * fell, from the
    named components (COMPONENTS), with r_f the match under the pattern that thresholds (x1, x2)
    choose at each transition's distance to the goal, or the standing pattern within
    `goal.stand_at_goal_m` of it.  x1 and x2 are numbers or arrays like `distance` (each
    transition's own).  With `goal.gallop_heading_deg` or `goal.turn_heading_deg` under 180,
    `bearing` (`goal_bearing` of the next observation, rad) is needed: a far goal further off the
    heading than the first asks for the bound, any goal further than the second for the trot."""
    band = band_index(distance, x1, x2)
    if goal.needs_bearing:
        if bearing is None:
            raise SkillswitchError("relabel: gallop_heading_deg or turn_heading_deg < 180 needs each transition's "
                                   "goal bearing")
        off = np.abs(bearing)
        band = np.where((band == 2) & (off > np.deg2rad(goal.gallop_heading_deg)), 1, band)
        band = np.where(off > np.deg2rad(goal.turn_heading_deg), 0, band)
    r_f = np.choose(band, [components[f"match_{name}"] for name in SWITCH_PATTERNS])
    if goal.stand_at_goal_m > 0:
        r_f = np.where(distance < goal.stand_at_goal_m, components["match_stand"], r_f)
    return pattern_free_reward(components, goal) + goal.weight_contact * r_f


class GoalTask:
    """N robots each chasing its own goal."""

    act_dim = NUM_JOINTS

    def __init__(self, config: GoalConfig, num: int = 1, seed: int | None = None):
        self.config = config
        self.num = int(num)
        self.rng = np.random.default_rng(seed)
        self.sim = A1Batch(self.num, friction=config.friction)
        self.patterns = {k: pattern(v["pattern"], v["duty"]) for k, v in config.clocks.items()}
        self.clocks = {k: PhaseClock(self.num, v["period"], DT) for k, v in config.clocks.items()}
        self.action_scale = np.tile(np.asarray(config.action_scale), 4)
        total = sum(config.rest_weights.values())
        self.rest_weights = {t: config.rest_weights[t] / total for t in R_E_TERMS}
        self.rest_reward = rewards.WeightedSum(self.rest_weights, REST_TERMS)
        self._rest_slots = rewards.term_slots(REST_TERMS)
        # the gaits' variants of the terms (the feet under the trunk), at the config's references
        self._rest_references = rewards.term_references(self.num, height_target=config.base_height_target,
                                                        swing_height=config.foot_swing_height)
        self.goal_xy = np.zeros((self.num, 2))
        # (N,) each episode's goal as `reset` drew it: m from the start, deg off the world x axis
        # (the heading of a standing start); `set_goal` leaves them
        self.drawn_goal_distance = np.zeros(self.num)
        self.drawn_goal_bearing_deg = np.zeros(self.num)
        self.steps = np.zeros(self.num, dtype=np.int64)
        self.x1, self.x2 = config.x1, config.x2   # the thresholds training uses (the CMA-ES mean)
        self.robot_thresholds = np.tile((config.x1, config.x2), (self.num, 1))   # (N, 2): each robot's episode's
        # callable(rng, n) -> (n, 2) thresholds for episodes that start; None: every robot uses (x1, x2)
        self.threshold_sampler = None
        self.layout = goal_layout(**config.expert_features, observe_thresholds=config.observe_thresholds)
        self.obs_dim = self.layout.dim
        # where the observation holds the switch distances; None unless the gating network observes them
        self.threshold_slice = self.layout.slice("switch_distances") if config.observe_thresholds else None
        self.previous_action = np.zeros((self.num, NUM_JOINTS))
        self.pushes = (RandomPushes(self.num, config.push_force, config.push_duration_s, config.push_interval_s, self.rng)
                       if config.push_force > 0 else None)
        self._never = np.zeros(self.num, dtype=bool)
        self._never.setflags(write=False)
        self._standing = np.ones((self.num, 4), dtype=bool)
        self._cos_fall_tilt = np.cos(np.deg2rad(FALL_TILT_DEG))
        self.falls = FallCounter(self.num)
        self.deployment = deployment_conditions(config.deployment, self.sim, self.rng)

    def set_thresholds(self, x1: float, x2: float) -> None:
        """The switch distances the contact reward uses from now on, on every robot (episodes
        that start later draw their own if `threshold_sampler` is set)."""
        if not 0 <= x1 < x2:
            raise SkillswitchError(f"switch distances need 0 <= x1 < x2, got x1={x1}, x2={x2}")
        self.x1, self.x2 = float(x1), float(x2)
        self.robot_thresholds[:] = (self.x1, self.x2)

    def fallen(self, s: RobotState) -> np.ndarray:
        """(N,) bool: down as the single-skill tasks define it (falls do not end goal episodes)."""
        return is_fallen(s, self._cos_fall_tilt)

    # ---------------------------------------------------------------- observation
    def distance(self, s: RobotState) -> np.ndarray:
        return np.linalg.norm(self.goal_xy - s.base_pos[:, :2], axis=1)

    def observe(self, s: RobotState) -> np.ndarray:
        layout = self.layout
        obs = np.empty((self.num, layout.dim), dtype=np.float32)
        write_state(obs, layout, s)
        delta = self.goal_xy - s.base_pos[:, :2]
        c, si = s.base_rot[:, 0, 0], s.base_rot[:, 1, 0]
        norm = np.maximum(np.hypot(c, si), 1e-9) * self.config.goal_distance_max
        goal = layout.slice("goal_xy")
        obs[:, goal.start] = (c * delta[:, 0] + si * delta[:, 1]) / norm
        obs[:, goal.start + 1] = (c * delta[:, 1] - si * delta[:, 0]) / norm
        for name in PERIODIC_EXPERTS:
            phase_features(self.clocks[name].phase, out=obs[:, layout.slice(f"phase_{name}")])
        for name in self.config.desired_contact_experts:
            obs[:, layout.slice(f"desired_contact_{name}")] = self.patterns[name].desired_contact(self.clocks[name].phase)
        bearing = goal_bearing(obs)
        c = self.config
        for block, rate_max in (("turn_command", c.turn_rate_max), ("speed_turn_command", c.speed_turn_rate_max)):
            if block in layout.names:
                obs[:, layout.slice(block)] = np.clip(c.turn_gain * bearing, -rate_max, rate_max)[:, None]
        if c.speed_commanded_experts:
            obs[:, layout.slice("speed_command")] = (c.speed_command_max * np.maximum(np.cos(bearing), 0.0))[:, None]
        if self.config.previous_action_experts:
            obs[:, layout.slice("previous_action")] = self.previous_action
        if self.threshold_slice is not None:
            obs[:, self.threshold_slice] = threshold_features(self.robot_thresholds, self.config.goal_distance_max)
        return obs

    # ---------------------------------------------------------------- episodes
    def reset(self, idx=None) -> np.ndarray:
        idx = np.arange(self.num) if idx is None else np.atleast_1d(idx)
        c = self.config
        if self.deployment is not None:
            self.deployment.reset(idx)
        fallen = self.rng.uniform(size=len(idx)) < c.fallen_start_prob
        if fallen.any():
            self.sim.reset_fallen(idx[fallen], self.rng)
        if (~fallen).any():
            self.sim.reset_standing(idx[~fallen], self.rng, joint_noise=c.reset_joint_noise)
        d = self.rng.uniform(0.0, c.goal_distance_max, size=len(idx))
        if c.near_goal_fraction > 0:   # the same draw scaled: no fraction, no extra draws, the same episodes
            near = self.rng.uniform(size=len(idx)) < c.near_goal_fraction
            d = np.where(near, d * (c.near_goal_distance_m / c.goal_distance_max), d)
        theta_deg = self.rng.uniform(-c.goal_angle_max_deg, c.goal_angle_max_deg, size=len(idx))
        theta = np.deg2rad(theta_deg)
        start = self.sim.state.base_pos[idx, :2]
        self.goal_xy[idx] = start + d[:, None] * np.stack((np.cos(theta), np.sin(theta)), axis=1)
        self.drawn_goal_distance[idx], self.drawn_goal_bearing_deg[idx] = d, theta_deg
        for clock in self.clocks.values():
            clock.reset(idx, self.rng.uniform(size=len(idx)))
        if self.threshold_sampler is not None:
            self.robot_thresholds[idx] = self.threshold_sampler(self.rng, len(idx))
        self.steps[idx] = 0
        self.previous_action[idx] = 0.0
        self.falls.reset(idx, started_down=fallen)
        if self.pushes is not None:
            self.pushes.reset(idx)
        return self.observe(self.sim.state)

    def set_goal(self, idx, goal_xy) -> None:
        """Move the goals of robots `idx` (e.g. a goal that moves away step by step)."""
        self.goal_xy[np.atleast_1d(idx)] = goal_xy

    # ---------------------------------------------------------------- stepping
    def rest_terms(self, s: RobotState) -> dict[str, np.ndarray]:
        """r_e's terms by name (REST_TERMS: R_E_TERMS and the foot-contact term), (N,) each."""
        return dict(zip(REST_TERMS, self.rest_table(s)))

    def rest_table(self, s: RobotState) -> np.ndarray:
        """`rest_terms` as one (len(REST_TERMS), N) table, rows in that order."""
        return rewards.term_table(s, self._rest_references, self._rest_slots)

    def components(self, s: RobotState, desired: dict[str, np.ndarray], fell: np.ndarray) -> dict[str, np.ndarray]:
        """The reward's components by name (COMPONENTS), (N,) each: r_g, r_e, the contact match
        under each switch pattern and standing, and `fell`."""
        c = self.config
        out = {"r_g": rewards.goal_tracking(s, self.goal_xy, c.base_height_target, c.speed_cap,
                                             c.normalized_goal_reward, c.goal_speed_power),
               "r_e": self.rest_reward(self.rest_table(s))}
        for name in SWITCH_PATTERNS:
            out[f"match_{name}"] = rewards.contact_match(s.foot_contact, desired[name], False)
        out["match_stand"] = rewards.contact_match(s.foot_contact, self._standing, False)
        out["fell"] = fell.astype(float)
        return out

    def step(self, actions: np.ndarray):
        """Returns obs, reward, terminated (never), truncated and info: "components" (by name,
        COMPONENTS) and "distance" (N,) to the goal."""
        if self.pushes is not None:
            self.pushes.apply(self.sim, self.steps)
        desired = {name: self.patterns[name].desired_contact(self.clocks[name].phase) for name in SWITCH_PATTERNS}
        s = self.sim.step(joint_targets(actions, self.action_scale, self.num))
        self.previous_action = np.array(actions, dtype=float)
        truncated = count_step(self.steps, self.config.episode_steps)
        for clock in self.clocks.values():
            clock.advance()
        fallen = self.fallen(s)
        fell = self.falls.update(fallen, on_its_feet(fallen, np.rad2deg(s.tilt), s.base_pos[:, 2]))
        comps = self.components(s, desired, fell)
        distance = self.distance(s)
        obs = self.observe(s)
        reward = relabel(comps, distance, self.robot_thresholds[:, 0], self.robot_thresholds[:, 1], self.config,
                         goal_bearing(obs))
        return obs, reward, self._never, truncated, {"components": comps, "distance": distance}
