"""Reward terms of the paper's Table 1, the weights of Table 2, and the goal-tracking terms.

Every term is a function of a batched RobotState (and task references) that
returns one value per robot, shape (N,).  Continuous terms use the RBF kernel
phi(x, xhat, alpha) = exp(alpha * |xhat - x|^2) with Table 1's (negative)
alpha: 1 at the reference, falling off with the squared error summed over the
quantity's components.  Tasks compose the terms; none is written twice.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # rewards need numpy only; the state comes from skillswitch.sim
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
    phi = exp(alpha * error(...)); `rbf_terms` evaluates several from their `error`s at once."""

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


def rbf_terms(errors: dict[str, np.ndarray], alphas: dict[str, float]) -> dict[str, np.ndarray]:
    """phi = exp(alpha * squared error) of each named term, (N,) each, by one product and one exp
    of the stacked errors: at one robot a step costs per numpy call, not per float."""
    alpha = np.fromiter((alphas[name] for name in errors), float, len(errors))
    return dict(zip(errors, np.exp(np.multiply(np.array(list(errors.values())), alpha[:, None]))))


# ---------------------------------------------------------------- Table 1 terms
@rbf_term(ALPHA_ORIENTATION)
def orientation(s: RobotState) -> np.ndarray:
    """Gravity vector in the base frame against straight down."""
    return squared_error(s.gravity_base, UPRIGHT_GRAVITY)


@rbf_term(ALPHA_HEIGHT)
def height(s: RobotState, target: float) -> np.ndarray:
    """Trunk height against its target."""
    return squared_error(s.base_pos[:, 2], target)


@rbf_term(ALPHA_VELOCITY)
def velocity_tracking(s: RobotState, target: np.ndarray, heading_frame: bool = False) -> np.ndarray:
    """Base velocity against a target velocity (trot, pace, bound, recovery): in the world
    frame (Table 1, the robot runs along +x) or, for a turning robot, the heading frame.  Its
    alpha here is Table 1's; a task gives its own (`velocity_alpha`) to `rbf_terms`."""
    return squared_error(s.lin_vel_heading if heading_frame else s.lin_vel_world, target)


def velocity_maximizing(s: RobotState, cap: float, heading_frame: bool = False) -> np.ndarray:
    """Table 1's gallop case v_x^2, with v_x clipped to [0, cap]: the printed term
    also pays for running backwards and grows without bound.  v_x is the world
    frame's (Table 1) or, for a turning robot, the heading frame's."""
    v_x = (s.lin_vel_heading if heading_frame else s.lin_vel_world)[:, 0]
    return np.clip(v_x, 0.0, cap) ** 2


@rbf_term(ALPHA_TORQUE)
def torque(s: RobotState) -> np.ndarray:
    return np.vecdot(s.joint_torque, s.joint_torque)


@rbf_term(ALPHA_JOINT_VELOCITY)
def joint_velocity(s: RobotState) -> np.ndarray:
    return np.vecdot(s.joint_vel, s.joint_vel)


def body_contact(s: RobotState) -> np.ndarray:
    """1 while no non-foot part of the robot touches the floor."""
    return np.logical_not(s.body_contact).astype(float)


def foot_contact(s: RobotState) -> np.ndarray:
    """1 while at least one foot touches the floor."""
    return np.logical_or.reduce(s.foot_contact, axis=1).astype(float)


@rbf_term(ALPHA_FOOT_PLACEMENT)
def foot_placement_recovery(s: RobotState, nominal_feet_base: np.ndarray) -> np.ndarray:
    """Feet in the base frame against their nominal-pose positions (4, 3)."""
    rel = s.foot_pos - s.base_pos[:, None, :]
    feet_base = np.einsum("nji,nkj->nki", s.base_rot, rel)
    return squared_error(feet_base.reshape(s.num, 12), nominal_feet_base.reshape(12))


@rbf_term(ALPHA_FOOT_PLACEMENT)
def foot_placement_gait(s: RobotState) -> np.ndarray:
    """Mean foot position under the trunk, on the floor plane (x, y): with
    heights included the term would carry a constant standing-height offset."""
    mean_xy = np.multiply(np.add.reduce(s.foot_pos[:, :, :2], axis=1), 0.25)
    return squared_error(mean_xy, s.base_pos[:, :2])


@rbf_term(ALPHA_SWING_STANCE)
def swing_stance(s: RobotState, swing_height: float) -> np.ndarray:
    """phi(h v, hhat v): a foot moving over the floor at speed v should be at the
    swing height hhat; a foot at rest (stance) may be anywhere, so a slipping
    stance foot is penalised too.  Summed over the four feet."""
    v_xy = s.foot_vel[:, :, :2]
    err = np.multiply(np.subtract(s.foot_pos[:, :, 2], swing_height), np.sqrt(np.vecdot(v_xy, v_xy)))
    return np.vecdot(err, err)


@rbf_term(ALPHA_YAW_RATE)
def yaw_rate(s: RobotState, target=0.0) -> np.ndarray:
    """Yaw rate against its target: 0 (hold the heading, Table 1) or a commanded turn rate."""
    return squared_error(s.yaw_rate, target)


def reference_contact(contact: np.ndarray, desired: np.ndarray, per_foot: bool = False) -> np.ndarray:
    """1 when all four feet match the desired contact pattern (Table 1); with
    `per_foot`, the fraction of feet that match (a denser variant)."""
    match = np.equal(contact, desired)
    return match.mean(axis=1) if per_foot else np.logical_and.reduce(match, axis=1).astype(float)


@rbf_term(ALPHA_ACTION_RATE)
def action_rate(action: np.ndarray, previous_action: np.ndarray) -> np.ndarray:
    """phi(a_t, a_{t-1}): how little the policy's action changed since the last step."""
    return squared_error(action, previous_action)


# ---------------------------------------------------------------- composing terms by name
RBF_ALPHAS = {term.__name__: term.alpha for term in (orientation, height, torque, joint_velocity, swing_stance,
                                                     yaw_rate, action_rate)} | {"foot_placement": ALPHA_FOOT_PLACEMENT}


def posture_errors(s: RobotState, base_height_target: float, foot_swing_height: float) -> dict[str, np.ndarray]:
    """The squared errors of the RBF terms that need only the state and the two references."""
    return {
        "orientation": orientation.error(s),
        "height": height.error(s, base_height_target),
        "torque": torque.error(s),
        "joint_velocity": joint_velocity.error(s),
        "swing_stance": swing_stance.error(s, foot_swing_height),
    }


def contact_terms(s: RobotState) -> dict[str, np.ndarray]:
    """The Table 1 terms that count contacts: body off the floor, a foot on it."""
    return {"body_contact": body_contact(s), "foot_contact": foot_contact(s)}


class WeightedSum:
    """sum_name weights[name] * terms[name] over the weights' nonzero names (each term must be
    there), as one product of a weight vector built once with the stacked terms."""

    def __init__(self, weights: dict[str, float]):
        self.names = tuple(name for name, w in weights.items() if w)
        self.vector = np.array([weights[name] for name in self.names])

    def __call__(self, terms: dict[str, np.ndarray]) -> np.ndarray:
        if not self.names:
            return np.zeros(np.shape(next(iter(terms.values()))))
        return self.vector @ np.array([terms[name] for name in self.names], dtype=float)


# ---------------------------------------------------------------- goal tracking
def goal_position(s: RobotState, goal_xy: np.ndarray) -> np.ndarray:
    """r_pg: horizontal distance to the goal."""
    return rbf(goal_xy, s.base_pos[:, :2], ALPHA_GOAL_POSITION)


def _goal_direction(s: RobotState, goal_xy: np.ndarray) -> np.ndarray:
    delta = goal_xy - s.base_pos[:, :2]
    return delta / np.maximum(np.linalg.norm(delta, axis=1, keepdims=True), 1e-6)


def goal_velocity(s: RobotState, goal_xy: np.ndarray, cap: float) -> np.ndarray:
    """r_vg = v^2, v the horizontal speed towards the goal clipped to [0, cap]:
    unclipped, v^2 is unbounded and also pays for running away."""
    v = (s.lin_vel_world[:, :2] * _goal_direction(s, goal_xy)).sum(axis=1)
    return np.clip(v, 0.0, cap) ** 2


def goal_heading(s: RobotState, goal_xy: np.ndarray) -> np.ndarray:
    """r_phig: unit vector from base to goal, in the base frame, against the base x axis."""
    direction = np.zeros((s.num, 3))
    direction[:, :2] = _goal_direction(s, goal_xy)
    in_base = np.einsum("nji,nj->ni", s.base_rot, direction)
    return rbf(in_base, np.array([1.0, 0.0, 0.0]), ALPHA_GOAL_HEADING)


def goal_tracking(s: RobotState, goal_xy: np.ndarray, height_target: float, speed_cap: float,
                  normalized: bool = False) -> np.ndarray:
    """r_g = r_hz r_phi (8 r_pg + 4 r_vg + 4 r_phig): tracking counts more the
    closer the trunk is to its nominal height and orientation.

    `normalized` scales r_vg by 1 / cap^2 and the sum by 1 / 16, so r_g lies in
    [0, 1] like r_f and r_e and the weights 0.6 / 0.2 / 0.2 mean what they say.
    The paper's raw r_g reaches 8 + 4 cap^2 + 4; at 2.6 m/s its 4 v^2 alone is ~27
    a step, which makes the contact term (at most 1) too small to choose a gait."""
    velocity = goal_velocity(s, goal_xy, speed_cap)
    total = 8.0 * goal_position(s, goal_xy) + 4.0 * (velocity / speed_cap ** 2 if normalized else velocity) \
        + 4.0 * goal_heading(s, goal_xy)
    return height(s, height_target) * orientation(s) * (total / 16.0 if normalized else total)
