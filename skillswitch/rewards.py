"""Reward terms of the paper's Table 1, the weights of Table 2, and the goal-tracking terms.

Every term is a function of a batched RobotState (and task references) that
returns one value per robot, shape (N,).  Continuous terms use the RBF kernel
phi(x, xhat, alpha) = exp(alpha * |xhat - x|^2) with Table 1's (negative)
alpha: 1 at the reference, falling off with the squared error summed over the
quantity's components.  A Table 1 term's formula is a compiled (numba) kernel
over the state's arrays; a task evaluates all of its terms in one compiled call
of those kernels (`skill_terms`, `rest_terms`), a table whose rows are the terms
by name.  None is written twice.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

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

# Table 2 columns, in order: the names of the single-skill reward components.
TERM_NAMES = (
    "orientation",     # w_phi
    "height",          # w_h
    "velocity",        # w_v
    "torque",          # w_tau
    "joint_velocity",  # w_qdot
    "body_contact",    # w_bg
    "foot_contact",    # w_fg
    "foot_placement",  # w_pf
    "swing_stance",    # w_hf
    "yaw_rate",        # w_psidot
    "reference_contact",  # w_f
    "action_rate",     # not in Table 2 (weight 0 there): smooth actions, against 25 Hz contact chatter
)

# Table 2 rows.
RECOVERY_WEIGHTS = dict(zip(TERM_NAMES, (0.189, 0.189, 0.114, 0.076, 0.076, 0.083, 0.083, 0.189, 0.000, 0.000, 0.000, 0.000)))
GAIT_WEIGHTS = dict(zip(TERM_NAMES, (0.068, 0.068, 0.170, 0.017, 0.017, 0.048, 0.000, 0.034, 0.034, 0.068, 0.476, 0.000)))


def squared_error(x, ref) -> np.ndarray:
    """|xhat - x|^2, (N,), for x of shape (N,) or (N, D) (summed over the last axis)."""
    err = np.subtract(ref, x)
    return np.square(err) if err.ndim == 1 else np.vecdot(err, err)


def rbf(x, ref, alpha: float) -> np.ndarray:
    """phi(x, xhat, alpha) = exp(alpha * |xhat - x|^2) for x of shape (N,) or
    (N, D): the squared error is summed over the last axis."""
    return np.exp(alpha * squared_error(x, ref))


class RBFTerm:
    """A continuous Table 1 term, defined by its squared error and its alpha: calling it gives
    phi = exp(alpha * error(...))."""

    def __init__(self, error, alpha: float):
        self.error = error
        self.alpha = alpha
        self.__name__ = error.__name__
        self.__doc__ = error.__doc__

    def __call__(self, *args, **kwargs) -> np.ndarray:
        return np.exp(self.alpha * self.error(*args, **kwargs))


def rbf_term(alpha: float):
    """Decorator: the squared-error function below is the RBF term of this alpha."""
    return lambda error: RBFTerm(error, alpha)


# ---------------------------------------------------------------- Table 1 terms
# Each term's formula is a compiled kernel over the state's arrays (a loop over the N robots), and
# the term by name reads those arrays from a RobotState.  The tasks evaluate all their terms in one
# compiled call (`skill_terms`, `rest_terms`, below): at one robot a step's cost is its count of
# numpy calls, not its floats.  Kernels that call each other live in this one file: numba's cache
# notices a change of the file a kernel is in, not of the files its callees are in.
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


@njit(cache=True)
def _orientation(gravity_base):
    return _squared_distance(gravity_base, _UPRIGHT_ROW)


@rbf_term(ALPHA_ORIENTATION)
def orientation(s: RobotState) -> np.ndarray:
    """Gravity vector in the base frame against straight down."""
    return _orientation(s.gravity_base)


@njit(cache=True)
def _height(base_pos, target):
    out = np.empty(base_pos.shape[0])
    for i in range(base_pos.shape[0]):
        d = target - base_pos[i, 2]
        out[i] = d * d
    return out


@rbf_term(ALPHA_HEIGHT)
def height(s: RobotState, target: float) -> np.ndarray:
    """Trunk height against its target."""
    return _height(s.base_pos, float(target))


@rbf_term(ALPHA_VELOCITY)
def velocity_tracking(s: RobotState, target: np.ndarray, heading_frame: bool = False) -> np.ndarray:
    """Base velocity against a target velocity (trot, pace, bound, recovery): in the world
    frame (Table 1, the robot runs along +x) or, for a turning robot, the heading frame.  Its
    alpha here is Table 1's; a task gives its own (`velocity_alpha`) to `skill_terms`."""
    return _squared_distance(s.lin_vel_heading if heading_frame else s.lin_vel_world,
                             np.asarray(target, dtype=float).reshape(1, -1))


@njit(cache=True)
def _velocity_maximizing(lin_vel, cap):
    out = np.empty(lin_vel.shape[0])
    for i in range(lin_vel.shape[0]):
        v_x = min(max(lin_vel[i, 0], 0.0), cap)
        out[i] = v_x * v_x
    return out


def velocity_maximizing(s: RobotState, cap: float, heading_frame: bool = False) -> np.ndarray:
    """Table 1's gallop case v_x^2, with v_x clipped to [0, cap]: the printed term
    also pays for running backwards and grows without bound.  v_x is the world
    frame's (Table 1) or, for a turning robot, the heading frame's."""
    return _velocity_maximizing(s.lin_vel_heading if heading_frame else s.lin_vel_world, float(cap))


@rbf_term(ALPHA_TORQUE)
def torque(s: RobotState) -> np.ndarray:
    return _squared_norm(s.joint_torque)


@rbf_term(ALPHA_JOINT_VELOCITY)
def joint_velocity(s: RobotState) -> np.ndarray:
    return _squared_norm(s.joint_vel)


@njit(cache=True)
def _body_contact(body_contact):
    out = np.empty(body_contact.shape[0])
    for i in range(body_contact.shape[0]):
        out[i] = 0.0 if body_contact[i] else 1.0
    return out


def body_contact(s: RobotState) -> np.ndarray:
    """1 while no non-foot part of the robot touches the floor."""
    return _body_contact(s.body_contact)


@njit(cache=True)
def _foot_contact(foot_contact):
    out = np.zeros(foot_contact.shape[0])
    for i in range(foot_contact.shape[0]):
        for f in range(foot_contact.shape[1]):
            if foot_contact[i, f]:
                out[i] = 1.0
    return out


def foot_contact(s: RobotState) -> np.ndarray:
    """1 while at least one foot touches the floor."""
    return _foot_contact(s.foot_contact)


@njit(cache=True)
def _foot_placement_recovery(foot_pos, base_pos, base_rot, nominal_feet_base):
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


@rbf_term(ALPHA_FOOT_PLACEMENT)
def foot_placement_recovery(s: RobotState, nominal_feet_base: np.ndarray) -> np.ndarray:
    """Feet in the base frame against their nominal-pose positions (4, 3)."""
    return _foot_placement_recovery(s.foot_pos, s.base_pos, s.base_rot, np.asarray(nominal_feet_base, dtype=float))


@njit(cache=True)
def _foot_placement_gait(foot_pos, base_pos):
    out = np.empty(foot_pos.shape[0])
    for i in range(foot_pos.shape[0]):
        total = 0.0
        for a in range(2):
            mean = (foot_pos[i, 0, a] + foot_pos[i, 1, a] + foot_pos[i, 2, a] + foot_pos[i, 3, a]) * 0.25
            d = base_pos[i, a] - mean
            total += d * d
        out[i] = total
    return out


@rbf_term(ALPHA_FOOT_PLACEMENT)
def foot_placement_gait(s: RobotState) -> np.ndarray:
    """Mean foot position under the trunk, on the floor plane (x, y): with
    heights included the term would carry a constant standing-height offset."""
    return _foot_placement_gait(s.foot_pos, s.base_pos)


@njit(cache=True)
def _swing_stance(foot_pos, foot_vel, swing_height):
    out = np.empty(foot_pos.shape[0])
    for i in range(foot_pos.shape[0]):
        total = 0.0
        for f in range(foot_pos.shape[1]):
            speed = math.sqrt(foot_vel[i, f, 0] * foot_vel[i, f, 0] + foot_vel[i, f, 1] * foot_vel[i, f, 1])
            e = (foot_pos[i, f, 2] - swing_height) * speed
            total += e * e
        out[i] = total
    return out


@rbf_term(ALPHA_SWING_STANCE)
def swing_stance(s: RobotState, swing_height: float) -> np.ndarray:
    """phi(h v, hhat v): a foot moving over the floor at speed v should be at the
    swing height hhat; a foot at rest (stance) may be anywhere, so a slipping
    stance foot is penalised too.  Summed over the four feet."""
    return _swing_stance(s.foot_pos, s.foot_vel, float(swing_height))


@njit(cache=True)
def _yaw_rate(yaw_rate, target):
    out = np.empty(yaw_rate.shape[0])
    for i in range(yaw_rate.shape[0]):
        d = target[i] - yaw_rate[i]
        out[i] = d * d
    return out


@rbf_term(ALPHA_YAW_RATE)
def yaw_rate(s: RobotState, target=0.0) -> np.ndarray:
    """Yaw rate against its target: 0 (hold the heading, Table 1) or a commanded turn rate (N,)."""
    return _yaw_rate(s.yaw_rate, np.broadcast_to(np.asarray(target, dtype=float), (s.num,)))


@njit(cache=True)
def _reference_contact(contact, desired, per_foot):
    out = np.empty(contact.shape[0])
    for i in range(contact.shape[0]):
        matched = 0
        for f in range(contact.shape[1]):
            if contact[i, f] == desired[i, f]:
                matched += 1
        out[i] = matched / contact.shape[1] if per_foot else (1.0 if matched == contact.shape[1] else 0.0)
    return out


def reference_contact(contact: np.ndarray, desired: np.ndarray, per_foot: bool = False) -> np.ndarray:
    """1 when all four feet match the desired contact pattern (Table 1); with
    `per_foot`, the fraction of feet that match (a denser variant)."""
    contact = np.asarray(contact, dtype=bool)
    return _reference_contact(contact, np.broadcast_to(np.asarray(desired, dtype=bool), contact.shape), bool(per_foot))


@rbf_term(ALPHA_ACTION_RATE)
def action_rate(action: np.ndarray, previous_action: np.ndarray) -> np.ndarray:
    """phi(a_t, a_{t-1}): how little the policy's action changed since the last step."""
    action = np.asarray(action)
    return _squared_distance(action, np.broadcast_to(np.asarray(previous_action, dtype=float), action.shape))


# ---------------------------------------------------------------- a task's terms in one call
# the terms of the state alone, foot placement last (a task chooses its reference): r_e's terms
# (tasks.goal) and the foot-contact term, `rest_terms`' rows
REST_TERM_NAMES = ("orientation", "height", "torque", "joint_velocity", "swing_stance", "body_contact", "foot_contact",
                   "foot_placement")
# rows of `skill_terms`' table (numba reads these as constants)
_REST_ROWS = np.arange(len(REST_TERM_NAMES))
_REST_ROWS_OF_SKILL = np.array([TERM_NAMES.index(name) for name in REST_TERM_NAMES])
_FOOT_PLACEMENT, _VELOCITY, _YAW_RATE, _REFERENCE_CONTACT, _ACTION_RATE = (
    TERM_NAMES.index(name) for name in ("foot_placement", "velocity", "yaw_rate", "reference_contact", "action_rate"))


@njit(cache=True)
def _rbf(error, alpha):
    return np.exp(alpha * error)


@njit(cache=True)
def _rest_terms_into(out, rows, gravity_base, base_pos, joint_torque, joint_vel, foot_pos, foot_vel, foot_contact,
                     body_contact, height_target, swing_height):
    """REST_TERM_NAMES' terms but the last (foot placement) into rows `rows[k]` of `out`."""
    out[rows[0]] = _rbf(_orientation(gravity_base), ALPHA_ORIENTATION)
    out[rows[1]] = _rbf(_height(base_pos, height_target), ALPHA_HEIGHT)
    out[rows[2]] = _rbf(_squared_norm(joint_torque), ALPHA_TORQUE)
    out[rows[3]] = _rbf(_squared_norm(joint_vel), ALPHA_JOINT_VELOCITY)
    out[rows[4]] = _rbf(_swing_stance(foot_pos, foot_vel, swing_height), ALPHA_SWING_STANCE)
    out[rows[5]] = _body_contact(body_contact)
    out[rows[6]] = _foot_contact(foot_contact)


@njit(cache=True)
def rest_terms(gravity_base, base_pos, joint_torque, joint_vel, foot_pos, foot_vel, foot_contact, body_contact,
               height_target, swing_height):
    """(len(REST_TERM_NAMES), N), unweighted, in that order; the feet placed under the trunk (the gaits')."""
    out = np.empty((len(REST_TERM_NAMES), base_pos.shape[0]))
    _rest_terms_into(out, _REST_ROWS, gravity_base, base_pos, joint_torque, joint_vel, foot_pos, foot_vel, foot_contact,
                     body_contact, height_target, swing_height)
    out[-1] = _rbf(_foot_placement_gait(foot_pos, base_pos), ALPHA_FOOT_PLACEMENT)
    return out


@njit(cache=True)
def skill_terms(gravity_base, base_pos, base_rot, lin_vel, joint_torque, joint_vel, foot_pos, foot_vel, foot_contact,
                body_contact, yaw_rate, actions, previous_action, desired_contact, nominal_feet_base, target_velocity,
                yaw_rate_target, height_target, swing_height, speed_cap, velocity_alpha, per_foot):
    """(len(TERM_NAMES), N), unweighted, in TERM_NAMES' order: a single skill's terms.  `lin_vel` is the
    velocity the task tracks (world or heading frame); `target_velocity` None: the gallop's
    `velocity_maximizing`; `desired_contact` None (recovery): no reference contact (0);
    `nominal_feet_base` None: the feet under the trunk (the gaits), else against those (recovery)."""
    out = np.empty((len(TERM_NAMES), base_pos.shape[0]))
    _rest_terms_into(out, _REST_ROWS_OF_SKILL, gravity_base, base_pos, joint_torque, joint_vel, foot_pos, foot_vel,
                     foot_contact, body_contact, height_target, swing_height)
    # numba compiles a branch on whether an argument is None only where that argument is the one used
    if nominal_feet_base is None:
        out[_FOOT_PLACEMENT] = _rbf(_foot_placement_gait(foot_pos, base_pos), ALPHA_FOOT_PLACEMENT)
    else:
        out[_FOOT_PLACEMENT] = _rbf(_foot_placement_recovery(foot_pos, base_pos, base_rot, nominal_feet_base),
                                    ALPHA_FOOT_PLACEMENT)
    if desired_contact is None:
        out[_REFERENCE_CONTACT] = 0.0
    else:
        out[_REFERENCE_CONTACT] = _reference_contact(foot_contact, desired_contact, per_foot)
    if target_velocity is None:
        out[_VELOCITY] = _velocity_maximizing(lin_vel, speed_cap)
    else:
        out[_VELOCITY] = _rbf(_squared_distance(lin_vel, target_velocity.reshape((1, target_velocity.shape[0]))),
                              velocity_alpha)
    out[_YAW_RATE] = _rbf(_yaw_rate(yaw_rate, yaw_rate_target), ALPHA_YAW_RATE)
    out[_ACTION_RATE] = _rbf(_squared_distance(actions, previous_action), ALPHA_ACTION_RATE)
    return out


class WeightedSum:
    """sum_name weights[name] * terms[name] over a table of terms whose rows are the terms `order`
    ((len(order), N)), as one product of a weight vector built once; a weighted name must be one
    of `order`."""

    def __init__(self, weights: dict[str, float], order: tuple[str, ...]):
        missing = sorted(name for name, w in weights.items() if w and name not in order)
        if missing:
            raise KeyError(f"weighted terms {missing} are not among the table's rows {list(order)}")
        self.vector = np.array([weights.get(name, 0.0) for name in order])

    def __call__(self, table: np.ndarray) -> np.ndarray:
        return self.vector @ table


# ---------------------------------------------------------------- goal tracking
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
    return height(s, height_target) * orientation(s) * (total / 16.0 if normalized else total)
