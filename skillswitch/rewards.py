"""Reward terms of the paper's Table 1, the weights of Table 2, and the goal-tracking terms.

A Table 1 term is one compiled (numba) function of two named records, the
robots' state s (a `RobotState`, or its `TermState` fields) and the task's
`TermReferences` r, that returns one value per robot, shape (N,);
`reward_term` registers it under its name, and TERM_NAMES (Table 2's columns)
is the order of registration.  Continuous terms
use the RBF kernel phi(x, xhat, alpha) = exp(alpha * |xhat - x|^2) with Table
1's (negative) alpha: 1 at the reference, falling off with the squared error
summed over the quantity's components (the action acceleration, not in the
paper, is a penalty instead: see its text).  A task evaluates the terms it names in
one compiled call of those same functions (`term_table`); a test calls each
one by name.  Table 2's rows are weights by term name (`weights_by_name`).
"""
from __future__ import annotations

import functools
import math
import operator
from collections import namedtuple
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import NUM_JOINTS

if TYPE_CHECKING:  # rewards need numpy and numba only; the state comes from skillswitch.sim
    from skillswitch.sim.physics import RobotState

# Table 1 shape parameters.
ALPHA_ORIENTATION = -2.35
ALPHA_HEIGHT = -51.16
ALPHA_VELOCITY = -18.42
ALPHA_TORQUE = -0.004
ALPHA_JOINT_VELOCITY = -0.032
ALPHA_FOOT_PLACEMENT = -51.16
ALPHA_SWING_STANCE = -460.50
ALPHA_YAW_RATE = -7.47
# Not in the paper: the action-rate term's shape. A change of 0.3 on every joint
# (action units in [-1, 1]) scores 0.34, a smooth 0.05 scores 0.97.
ALPHA_ACTION_RATE = -1.0
# Goal-tracking shape parameters (paper, Sec. 2.2.4).
ALPHA_GOAL_POSITION = -0.74
ALPHA_GOAL_HEADING = -2.35

UPRIGHT_GRAVITY = np.array([0.0, 0.0, -1.0])
_UPRIGHT_ROW = UPRIGHT_GRAVITY.reshape(1, 3)   # `_squared_distance`'s one-row reference


# The RobotState fields a term may read, the only ones a task's table hands numba: a compiled
# call's cost grows with its count of arrays.
TermState = namedtuple("TermState", ("gravity_base", "base_pos", "base_rot", "lin_vel_world", "lin_vel_heading",
                                     "joint_torque", "joint_vel", "foot_pos", "foot_vel", "foot_contact",
                                     "body_contact", "yaw_rate"))
_term_state = operator.attrgetter(*TermState._fields)   # RobotState -> TermState's fields, one plain tuple


class TermReferences(NamedTuple):
    """What a task gives its terms besides the state: the step's action, the references the state is
    compared with, and which of a term's Table 1 variants the task uses."""

    # the fields that change every step (`at_step`)
    action: np.ndarray             # (N, 12) the action of this step
    previous_action: np.ndarray    # (N, 12) the action of the step before
    action_before_previous: np.ndarray   # (N, 12) the action two steps before
    desired_contact: np.ndarray    # (N, 4) bool: the gait pattern's feet down
    # the task's
    nominal_feet_base: np.ndarray  # (4, 3) the feet in the base frame in the nominal pose
    target_velocity: np.ndarray    # (N, 3) m/s, each robot's
    yaw_rate_target: np.ndarray    # (N,) rad/s
    height_target: float           # m, the trunk's
    swing_height: float            # m, a moving foot's
    speed_cap: float               # m/s, where the gallop's v_x^2 stops growing
    velocity_alpha: float          # the velocity term's RBF alpha (Table 1: ALPHA_VELOCITY)
    foot_placement_alpha: float    # the foot-placement term's RBF alpha (Table 1: ALPHA_FOOT_PLACEMENT)
    foot_placement_upright: bool   # recovery's foot placement paid in proportion to the trunk's uprightness
    heading_frame: bool            # velocity in the heading frame (a turning robot), else the world frame
    maximize_speed: bool           # the gallop's v_x^2 instead of tracking target_velocity
    feet_under_trunk: bool         # foot placement: the gaits' mean foot under the trunk, else nominal_feet_base
    track_contact: bool            # false (recovery): no contact pattern, the reference-contact term is 0
    per_foot_contact: bool         # reference contact as the fraction of matching feet, not all four

    def at_step(self, action, previous_action, action_before_previous, desired_contact) -> TermReferences:
        """These references with this step's action, the two before it and the contact pattern."""
        return self._make((action, previous_action, action_before_previous, desired_contact) + self[4:])


def term_references(num: int, **given) -> TermReferences:
    """TermReferences of `num` robots: those `given` by name, the others those of a robot that holds
    still (zero actions, velocities and yaw rate), its feet under the trunk, with no contact pattern.
    A length not given is NaN, so that a term that reads it says so."""
    unknown = sorted(set(given) - set(TermReferences._fields))
    if unknown:
        raise SkillswitchError(f"unknown term reference(s) {', '.join(unknown)}; "
                               f"valid: {', '.join(TermReferences._fields)}")
    still = TermReferences(
        action=np.zeros((num, NUM_JOINTS)), previous_action=np.zeros((num, NUM_JOINTS)),
        action_before_previous=np.zeros((num, NUM_JOINTS)),
        desired_contact=np.zeros((num, 4), dtype=bool), nominal_feet_base=np.zeros((4, 3)),
        target_velocity=np.zeros((num, 3)), yaw_rate_target=np.zeros(num), height_target=math.nan, swing_height=math.nan,
        speed_cap=math.nan, velocity_alpha=ALPHA_VELOCITY, foot_placement_alpha=ALPHA_FOOT_PLACEMENT,
        foot_placement_upright=False, heading_frame=False, maximize_speed=False, feet_under_trunk=True,
        track_contact=False, per_foot_contact=False)
    return still._replace(**given)


def squared_error(x, ref) -> np.ndarray:
    """|xhat - x|^2, (N,), for x of shape (N,) or (N, D) (summed over the last axis)."""
    err = np.subtract(ref, x)
    return np.square(err) if err.ndim == 1 else np.vecdot(err, err)


def rbf(x, ref, alpha: float) -> np.ndarray:
    """phi(x, xhat, alpha) = exp(alpha * |xhat - x|^2) for x of shape (N,) or
    (N, D): the squared error is summed over the last axis."""
    return np.exp(alpha * squared_error(x, ref))


# ---------------------------------------------------------------- Table 1 terms
# Each term is a compiled function of (s, r), a loop over the N robots, and `term_table` composes
# them into one compiled call: at one robot a step's cost is its count of numpy calls, not its
# floats.  Terms and the kernels they call live in this one file: numba's cache notices a change of
# the file a kernel is in, not of the files its callees are in.
TERMS: dict = {}   # term name -> its compiled function, in Table 2's column order


def reward_term(formula):
    """Decorator: compile `formula(s: RobotState, r: TermReferences) -> (N,)` and make it the reward
    term named after it; Table 2's rows weight it by that name."""
    # inlined into the table: a compiled call passes its records field by field, which costs a term more than its floats
    term = njit(cache=True, inline="always")(formula)
    TERMS[formula.__name__] = term
    return term


@njit(cache=True)
def _rbf(error, alpha):
    return np.exp(alpha * error)


@njit(cache=True)
def _squared_distance(x, ref):
    """|ref - x|^2 of each row of x (N, D), against ref's own row (ref (N, D)) or its one row (ref (1, D))."""
    out = np.empty(x.shape[0])
    shared = ref.shape[0] == 1
    for i in range(x.shape[0]):
        r = 0 if shared else i
        total = 0.0
        for j in range(x.shape[1]):
            d = ref[r, j] - x[i, j]
            total += d * d
        out[i] = total
    return out


@njit(cache=True)
def _squared_norm(x):
    """|x|^2 of each row of x (N, D)."""
    return _squared_distance(x, np.zeros((1, x.shape[1])))


@reward_term
def orientation(s, r):
    """w_phi: gravity in the base frame against straight down."""
    return _rbf(_squared_distance(s.gravity_base, _UPRIGHT_ROW), ALPHA_ORIENTATION)


@reward_term
def height(s, r):
    """w_h: trunk height against its target."""
    base_pos = s.base_pos   # a field read once: each read of a record's array counts a reference
    error = np.empty(base_pos.shape[0])
    for i in range(base_pos.shape[0]):
        d = r.height_target - base_pos[i, 2]
        error[i] = d * d
    return _rbf(error, ALPHA_HEIGHT)


@reward_term
def velocity(s, r):
    """w_v: base velocity against the target velocity (trot, pace, bound, recovery), in the world
    frame (Table 1, the robot runs along +x) or, for a turning robot, the heading frame.  With
    `maximize_speed`, Table 1's gallop case v_x^2, v_x clipped to [0, speed_cap]: the printed term
    also pays for running backwards and grows without bound."""
    lin_vel = s.lin_vel_heading if r.heading_frame else s.lin_vel_world
    if not r.maximize_speed:
        return _rbf(_squared_distance(lin_vel, r.target_velocity), r.velocity_alpha)
    out = np.empty(lin_vel.shape[0])
    for i in range(lin_vel.shape[0]):
        v_x = min(max(lin_vel[i, 0], 0.0), r.speed_cap)
        out[i] = v_x * v_x
    return out


@reward_term
def torque(s, r):
    """w_tau: joint torques against none."""
    return _rbf(_squared_norm(s.joint_torque), ALPHA_TORQUE)


@reward_term
def joint_velocity(s, r):
    """w_qdot: joint velocities against none."""
    return _rbf(_squared_norm(s.joint_vel), ALPHA_JOINT_VELOCITY)


@reward_term
def body_contact(s, r):
    """w_bg: 1 while no non-foot part of the robot touches the floor."""
    contact = s.body_contact
    out = np.empty(contact.shape[0])
    for i in range(contact.shape[0]):
        out[i] = 0.0 if contact[i] else 1.0
    return out


@reward_term
def foot_contact(s, r):
    """w_fg: 1 while at least one foot touches the floor."""
    contact = s.foot_contact
    out = np.zeros(contact.shape[0])
    for i in range(contact.shape[0]):
        for f in range(contact.shape[1]):
            if contact[i, f]:
                out[i] = 1.0
    return out


@njit(cache=True)
def _mean_foot_off_trunk(foot_pos, base_pos):
    """|base - mean foot|^2 on the floor plane (x, y): with heights included the gaits' foot
    placement would carry a constant standing-height offset."""
    out = np.empty(foot_pos.shape[0])
    for i in range(foot_pos.shape[0]):
        total = 0.0
        for a in range(2):
            mean = (foot_pos[i, 0, a] + foot_pos[i, 1, a] + foot_pos[i, 2, a] + foot_pos[i, 3, a]) * 0.25
            d = base_pos[i, a] - mean
            total += d * d
        out[i] = total
    return out


@njit(cache=True)
def _feet_off_nominal(foot_pos, base_pos, base_rot, nominal_feet_base):
    """sum over feet of |nominal - foot|^2, the feet in the base frame."""
    out = np.empty(foot_pos.shape[0])
    for i in range(foot_pos.shape[0]):
        total = 0.0
        for f in range(foot_pos.shape[1]):
            for a in range(3):   # the foot in the base frame: column a of the rotation against foot - base
                in_base = 0.0
                for w in range(3):
                    in_base += base_rot[i, w, a] * (foot_pos[i, f, w] - base_pos[i, w])
                d = nominal_feet_base[f, a] - in_base
                total += d * d
        out[i] = total
    return out


@njit(cache=True)
def _upright_fraction(base_rot):
    """The trunk's up axis against the world's, clipped at 0: 1 upright, 0 on its side or back."""
    out = np.empty(base_rot.shape[0])
    for i in range(base_rot.shape[0]):
        out[i] = max(base_rot[i, 2, 2], 0.0)
    return out


@reward_term
def foot_placement(s, r):
    """w_pf: the gaits' mean foot position under the trunk, or (recovery, not `feet_under_trunk`) the
    feet in the base frame against their nominal-pose positions; with `foot_placement_upright`, paid
    in proportion to how upright the trunk is (in the base frame a robot on its back can hold its feet
    in the standing pose, and a kernel wide enough to reach a sitting robot would pay it for that)."""
    if r.feet_under_trunk:
        return _rbf(_mean_foot_off_trunk(s.foot_pos, s.base_pos), r.foot_placement_alpha)
    placed = _rbf(_feet_off_nominal(s.foot_pos, s.base_pos, s.base_rot, r.nominal_feet_base), r.foot_placement_alpha)
    return placed * _upright_fraction(s.base_rot) if r.foot_placement_upright else placed


@reward_term
def swing_stance(s, r):
    """w_hf: phi(h v, hhat v): a foot moving over the floor at speed v should be at the swing
    height hhat; a foot at rest (stance) may be anywhere, so a slipping stance foot is penalised
    too.  Summed over the four feet."""
    foot_pos, foot_vel = s.foot_pos, s.foot_vel
    error = np.empty(foot_pos.shape[0])
    for i in range(foot_pos.shape[0]):
        total = 0.0
        for f in range(foot_pos.shape[1]):
            speed = math.sqrt(foot_vel[i, f, 0] * foot_vel[i, f, 0] + foot_vel[i, f, 1] * foot_vel[i, f, 1])
            e = (foot_pos[i, f, 2] - r.swing_height) * speed
            total += e * e
        error[i] = total
    return _rbf(error, ALPHA_SWING_STANCE)


@reward_term
def yaw_rate(s, r):
    """w_psidot: yaw rate against its target: 0 (hold the heading, Table 1) or a commanded turn rate."""
    rate, target = s.yaw_rate, r.yaw_rate_target
    error = np.empty(rate.shape[0])
    for i in range(rate.shape[0]):
        d = target[i] - rate[i]
        error[i] = d * d
    return _rbf(error, ALPHA_YAW_RATE)


@njit(cache=True)
def contact_match(contact, desired, per_foot):
    """1 where all feet of `contact` (N, F) match `desired` (N, F) (Table 1); with `per_foot`, the
    fraction of feet that match (a denser variant)."""
    out = np.empty(contact.shape[0])
    for i in range(contact.shape[0]):
        matched = 0
        for f in range(contact.shape[1]):
            if contact[i, f] == desired[i, f]:
                matched += 1
        out[i] = matched / contact.shape[1] if per_foot else (1.0 if matched == contact.shape[1] else 0.0)
    return out


@reward_term
def reference_contact(s, r):
    """w_f: the feet against the gait's contact pattern (`contact_match`); 0 without one (recovery)."""
    if not r.track_contact:
        return np.zeros(s.foot_contact.shape[0])
    return contact_match(s.foot_contact, r.desired_contact, r.per_foot_contact)


@reward_term
def action_rate(s, r):
    """Not in Table 2 (weight 0 there): phi(a_t, a_{t-1}), how little the policy's action changed
    since the last step; smooth actions, against 25 Hz contact chatter."""
    return _rbf(_squared_distance(r.action, r.previous_action), ALPHA_ACTION_RATE)


@reward_term
def action_acceleration(s, r):
    """Not in Table 2, and not a kernel: -|a_t - 2 a_{t-1} + a_{t-2}|^2, a penalty on how much the
    action's change changed (<= 0; its weight charges it).  Against control-rate chatter: an
    action flipping sign every step has a second difference of 4x its amplitude, a 0.4 s stride's
    (2 pi dt / 0.4 s)^2 = 0.39x, so a stride pays ~100x less than chatter, and a steady change
    nothing.  A kernel exp(-alpha |.|^2) has no gradient once the actions chatter
    (docs/experiments.md): the penalty keeps one everywhere."""
    # (a_t - a_{t-1}) - (a_{t-1} - a_{t-2}): this step's change against the last one
    return -_squared_distance(r.action - r.previous_action, r.previous_action - r.action_before_previous)


TERM_NAMES = tuple(TERMS)   # Table 2's columns


# ---------------------------------------------------------------- a task's terms in one call
def _fill_rows(terms: tuple):
    """A compiled fill(out, slots, s, r, k) that writes the value of terms[j] into row slots[k + j] of
    out, skipping those whose slot is -1: the terms one after another, inlined into the caller (numba
    types a loop over a tuple of functions as calls through pointers, an experimental feature)."""
    if not terms:
        return njit(inline="always")(lambda out, slots, s, r, k: None)
    first, rest = terms[0], _fill_rows(terms[1:])

    @njit(inline="always")
    def fill(out, slots, s, r, k):
        if slots[k] >= 0:
            out[slots[k]] = first(s, r)
        rest(out, slots, s, r, k + 1)
    return fill


_FILL_ROWS = _fill_rows(tuple(TERMS.values()))


@njit(cache=True)
def _term_table(slots, state_fields, reference_fields):
    """The table of `term_table`, from the fields of the state (TermState's) and of the references as
    plain tuples: numba types a named tuple argument field by field in Python, a plain tuple in C."""
    s = TermState(*state_fields)
    r = TermReferences(*reference_fields)
    rows = 0
    for k in range(slots.shape[0]):
        rows += slots[k] >= 0
    out = np.empty((rows, s.base_pos.shape[0]))
    _FILL_ROWS(out, slots, s, r, 0)
    return out


def _check_term_names(names, what: str) -> None:
    unknown = sorted(set(names) - set(TERM_NAMES))
    if unknown:
        raise SkillswitchError(f"{what} unknown reward term(s) {', '.join(map(repr, unknown))}; "
                               f"valid terms: {', '.join(TERM_NAMES)}")


def term_slots(names) -> np.ndarray:
    """Which terms a table holds, and in which rows: for each of TERM_NAMES, its row among `names`
    (-1: not evaluated).  Built once per task."""
    names = tuple(names)
    _check_term_names(names, "a table of")
    return np.array([names.index(name) if name in names else -1 for name in TERM_NAMES])


def _one_type(fields: tuple) -> tuple:
    """`fields` with every array C-contiguous and every float array float64: numba compiles a kernel
    once per combination of its arguments' types, so a float32 action or a strided view of the state
    would each cost another compile of every term (seconds each, on every fresh install)."""
    return tuple(np.ascontiguousarray(f, np.float64 if f.dtype.kind == "f" else None) if isinstance(f, np.ndarray)
                 else f for f in fields)


def term_table(s: RobotState, r: TermReferences, slots: np.ndarray) -> np.ndarray:
    """The unweighted terms that `slots` (`term_slots(names)`) names, of state s under references r, in
    one compiled call of the terms: (len(names), N), rows in names' order."""
    return _term_table(slots, _one_type(_term_state(s)), _one_type(tuple(r)))


def term_values(s: RobotState, r: TermReferences, names=TERM_NAMES) -> dict[str, np.ndarray]:
    """The terms `names` by name, (N,) each, as a task's `term_table` computes them."""
    names = tuple(names)
    return dict(zip(names, term_table(s, r, term_slots(names))))


# ---------------------------------------------------------------- Table 2
def weights_by_name(**weights: float) -> dict[str, float]:
    """A weight row by term name: every term of TERM_NAMES, 0 where not `weights`."""
    _check_term_names(weights, "weights for")
    return {name: weights.get(name, 0.0) for name in TERM_NAMES}


RECOVERY_WEIGHTS = weights_by_name(orientation=0.189, height=0.189, velocity=0.114, torque=0.076, joint_velocity=0.076,
                                   body_contact=0.083, foot_contact=0.083, foot_placement=0.189)
GAIT_WEIGHTS = weights_by_name(orientation=0.068, height=0.068, velocity=0.170, torque=0.017, joint_velocity=0.017,
                               body_contact=0.048, foot_placement=0.034, swing_stance=0.034, yaw_rate=0.068,
                               reference_contact=0.476)


class WeightedSum:
    """sum_name weights[name] * terms[name] over a table of terms whose rows are the terms `order`
    ((len(order), N)), as one product of a weight vector built once; a weighted name must be one
    of `order`."""

    def __init__(self, weights: dict[str, float], order: tuple[str, ...]):
        missing = sorted(name for name, w in weights.items() if w and name not in order)
        if missing:
            raise SkillswitchError(f"weighted terms {missing} are not among the table's rows {list(order)}")
        self.vector = np.array([weights.get(name, 0.0) for name in order])

    def __call__(self, table: np.ndarray) -> np.ndarray:
        return self.vector @ table


# ---------------------------------------------------------------- goal tracking
_UPRIGHT_SLOTS = term_slots(("height", "orientation"))   # r_g's r_hz and r_phi


@functools.lru_cache(maxsize=16)
def _upright_references(num: int, height_target: float) -> TermReferences:
    """r_hz's references, built once per batch size and height (no term writes its references)."""
    return term_references(num, height_target=height_target)


def goal_position(s: RobotState, goal_xy: np.ndarray) -> np.ndarray:
    """r_pg: horizontal distance to the goal."""
    return rbf(goal_xy, s.base_pos[:, :2], ALPHA_GOAL_POSITION)


def _goal_direction(s: RobotState, goal_xy: np.ndarray) -> np.ndarray:
    delta = goal_xy - s.base_pos[:, :2]
    return delta / np.maximum(np.linalg.norm(delta, axis=1, keepdims=True), 1e-6)


def goal_velocity(s: RobotState, goal_xy: np.ndarray, cap: float, power: float = 2.0) -> np.ndarray:
    """r_vg = v^power (the paper's v^2), v the horizontal speed towards the goal clipped to
    [0, cap]: unclipped, v^2 is unbounded and also pays for running away."""
    v = (s.lin_vel_world[:, :2] * _goal_direction(s, goal_xy)).sum(axis=1)
    return np.clip(v, 0.0, cap) ** power


def goal_heading(s: RobotState, goal_xy: np.ndarray) -> np.ndarray:
    """r_phig: unit vector from base to goal, in the base frame, against the base x axis."""
    direction = np.zeros((s.num, 3))
    direction[:, :2] = _goal_direction(s, goal_xy)
    in_base = np.einsum("nji,nj->ni", s.base_rot, direction)
    return rbf(in_base, np.array([1.0, 0.0, 0.0]), ALPHA_GOAL_HEADING)


def goal_tracking(s: RobotState, goal_xy: np.ndarray, height_target: float, speed_cap: float,
                  normalized: bool = False, speed_power: float = 2.0) -> np.ndarray:
    """r_g = r_hz r_phi (8 r_pg + 4 r_vg + 4 r_phig): tracking counts more the
    closer the trunk is to its nominal height and orientation.

    `normalized` scales r_vg by 1 / cap^power and the sum by 1 / 16, so r_g lies in
    [0, 1] like r_f and r_e and the weights 0.6 / 0.2 / 0.2 mean what they say.
    The paper's raw r_g reaches 8 + 4 cap^2 + 4; at 2.6 m/s its 4 v^2 alone is ~27
    a step, which makes the contact term (at most 1) too small to choose a gait.
    `speed_power` 1 pays speed towards the goal linearly: normalized, v^2 / cap^2
    pays a 0.8 m/s trot 0.04 of the term's range."""
    velocity = goal_velocity(s, goal_xy, speed_cap, speed_power)
    total = 8.0 * goal_position(s, goal_xy) + 4.0 * (velocity / speed_cap ** speed_power if normalized else velocity) \
        + 4.0 * goal_heading(s, goal_xy)
    hz, phi = term_table(s, _upright_references(s.num, float(height_target)), _UPRIGHT_SLOTS)
    return hz * phi * (total / 16.0 if normalized else total)
