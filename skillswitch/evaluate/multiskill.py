"""Evaluation of the multi-skill policy: goals reached, falls survived, which expert leads where.

`evaluate_multiskill` runs deterministic goal-reaching episodes (one batch of
robots, seeds training never uses) and reports how often the goal is reached,
how often the robot falls and gets up again, and, per distance band of the
switch thresholds (near: d < x1, mid: x1 <= d < x2, far: d >= x2), how the
gating network weighs the experts and which gait the feet actually show.
That is the paper's claim in numbers: trot near the goal, bound in between,
gallop far away, recovery after a fall.  `evaluate.showcase` films the same claim in one run.
"""
from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.gait_classifier import classify_gait
from skillswitch.evaluate.rollout import DT
from skillswitch.evaluate.transitions import transition_statistics
from skillswitch.policies.multiskill import MultiSkillPolicy, trained_goal_config
from skillswitch.tasks.deployment import NOMINAL, DeploymentConfig
from skillswitch.tasks.falls import ON_FEET_HOLD_STEPS, RECOVERY_DEADLINE_S, FallCounter, on_its_feet
from skillswitch.tasks.goal import BANDS, EXPERTS, GOAL_REACHED_M, SWITCH_PATTERNS, GoalConfig, GoalTask, band_index
from skillswitch.tasks.objectives import EpisodeTotals
from skillswitch.tasks.sensors import EXACT_SENSING
from skillswitch.tasks.runner import Step, run


FRONT_ANGLE_DEG = 45.0            # the second batch's goals lie within this of the initial heading
# classify_gait needs three touchdowns per foot: three 0.4 s strides
MIN_GAIT_SEGMENT_S = 1.2

AT_GOAL, DOWN = 3, 4              # further step contexts, after the band indices 0, 1, 2
CONTEXTS = BANDS + ("at_goal", "down")

_DEADLINE_STEPS = int(round(RECOVERY_DEADLINE_S / DT))


# ---------------------------------------------------------------------- rollouts
@dataclasses.dataclass
class GoalRollout:
    """Per-step records of a batch, taken after each policy step: arrays (T, N, ...)."""

    distance: np.ndarray        # trunk to goal on the floor plane, m
    weights: np.ndarray         # (T, N, 5) gating weights, EXPERTS order
    foot_contact: np.ndarray    # (T, N, 4) FR, FL, RR, RL
    forward_speed: np.ndarray   # heading-frame forward velocity, m/s
    velocity: np.ndarray        # (T, N, 3) trunk linear velocity, world frame, m/s
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    tilt_deg: np.ndarray
    height: np.ndarray
    fallen: np.ndarray          # GoalTask.fallen: the trunk, a hip or a thigh on the floor, or tilted past 60 deg
    goal_xy: np.ndarray         # (T, N, 2)
    qpos: np.ndarray | None     # (T, N, nq) when recorded, for video
    # (N,) each episode's goal as the task drew it at reset (GoalTask.drawn_goal_*)
    goal_distance: np.ndarray   # m from the start
    goal_bearing_deg: np.ndarray  # off the initial heading


StepHook = Callable[[GoalTask, int], None]
Wrap = Callable[[GoalTask], GoalTask]   # e.g. tasks.sensors.SensedTask around the task


def evaluation_goal_config(policy: MultiSkillPolicy, **overrides) -> GoalConfig:
    """The goal task `policy` was trained on (its metadata's goal_config, defaults where absent),
    with the experts' own clocks, the policy's switch distances, standing starts (an
    evaluation measures falls the policy causes, not ones it is started in) and the nominal
    model unless `overrides` name deployment conditions (the sensing is `wrap`'s)."""
    return trained_goal_config(policy, **{"fallen_start_prob": 0.0, "near_goal_fraction": 0.0, "deployment": NOMINAL,
                                          **EXACT_SENSING, **overrides})


def run_goal_episodes(policy: MultiSkillPolicy, task: GoalTask, steps: int, before_step: StepHook | None = None,
                      record_qpos: bool = False, on_step: Callable[[Step], None] | None = None) -> GoalRollout:
    """Step a freshly reset `task` `steps` times with `policy`'s deterministic action.

    `before_step(task, t)` may push robots or move goals before step t; the
    observation is then taken again, so the policy sees the goal it is judged on.
    `on_step(step)` sees every step too (e.g. `tasks.objectives.EpisodeTotals.add`)."""
    rec = {k: [] for k in ("distance", "weights", "foot_contact", "forward_speed", "velocity", "roll_deg", "pitch_deg",
                           "tilt_deg", "height", "fallen", "goal_xy", "qpos")}

    def act(obs: np.ndarray, t: int) -> np.ndarray:
        mean, _, weights = policy.gaussian(obs)
        rec["weights"].append(weights)
        return np.tanh(mean)   # policy.act(obs), with the weights from the same pass

    def record(step: Step) -> None:
        s = step.state
        rec["distance"].append(step.info["distance"])
        rec["foot_contact"].append(s.foot_contact)
        rec["forward_speed"].append(s.lin_vel_heading[:, 0])
        rec["velocity"].append(s.lin_vel_world.copy())
        roll_pitch = np.rad2deg(s.rpy[:, :2])
        rec["roll_deg"].append(roll_pitch[:, 0])
        rec["pitch_deg"].append(roll_pitch[:, 1])
        rec["tilt_deg"].append(np.rad2deg(s.tilt))
        rec["height"].append(s.base_pos[:, 2])
        rec["fallen"].append(task.fallen(s))
        rec["goal_xy"].append(task.goal_xy.copy())
        if record_qpos:
            rec["qpos"].append(np.array([d.qpos for d in task.sim.datas]))
        if on_step is not None:
            on_step(step)

    drawn = {"goal_distance": task.drawn_goal_distance.copy(), "goal_bearing_deg": task.drawn_goal_bearing_deg.copy()}
    run(task, act, steps, on_step=record, before_step=before_step)
    out = {k: np.array(v) for k, v in rec.items()}
    out["qpos"] = out["qpos"] if record_qpos else None
    return GoalRollout(**out, **drawn)


# ---------------------------------------------------------------------- falls and contexts
@dataclasses.dataclass(frozen=True)
class Fall:
    onset: int                  # first step recorded fallen
    upright_step: int | None    # step at which the next complete 0.5 s hold on its feet begins; None: not in the record
    recovered: bool | None      # that hold was complete within 3 s of the onset; None: the record ended too soon to tell


def robot_falls(fallen: np.ndarray, tilt_deg: np.ndarray, height: np.ndarray) -> list[Fall]:
    """The falls of one robot's record (T,) of a standing start, as the goal task counts them
    (`tasks.falls.FallCounter`: down after 0.5 s on its feet).  A fall lasts until the robot is
    back on its feet for 0.5 s, and counts as recovered if that hold is complete within 3 s of
    the onset, as in single-skill recovery."""
    up = on_its_feet(fallen, tilt_deg, height)
    counter = FallCounter(1)
    onsets = [t for t in range(len(fallen)) if counter.update(fallen[t:t + 1], up[t:t + 1])[0]]
    # hold_starts[t]: steps t .. t + 0.5 s are all up (only holds complete within the record)
    hold_starts = (np.lib.stride_tricks.sliding_window_view(up, ON_FEET_HOLD_STEPS).all(axis=1)
                   if len(up) >= ON_FEET_HOLD_STEPS else np.zeros(0, bool))
    falls = []
    for t in onsets:
        later = np.flatnonzero(hold_starts[t:])
        upright = t + int(later[0]) if later.size else None
        in_time = upright is not None and upright + ON_FEET_HOLD_STEPS <= t + _DEADLINE_STEPS
        told = in_time or len(fallen) - t >= _DEADLINE_STEPS
        falls.append(Fall(t, upright, in_time if told else None))
    return falls


def step_contexts(r: GoalRollout, x1: float, x2: float) -> tuple[np.ndarray, list[list[Fall]]]:
    """(T, N) index into CONTEXTS per step (down from a fall until upright again, else at the goal,
    else the distance band) and each robot's falls."""
    context = band_index(r.distance, x1, x2)
    context[r.distance < GOAL_REACHED_M] = AT_GOAL
    falls = []
    for n in range(r.distance.shape[1]):
        robot = robot_falls(r.fallen[:, n], r.tilt_deg[:, n], r.height[:, n])
        for f in robot:
            context[f.onset:f.upright_step, n] = DOWN
        falls.append(robot)
    return context, falls


def true_stretches(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def leading_fractions(weights: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """(5,) the fraction of the steps in `mask` (T, N) on which each expert (EXPERTS order) has the
    largest of `weights` (T, N, 5); None if `mask` selects no step."""
    steps = int(mask.sum())
    return np.bincount(weights[mask].argmax(axis=1), minlength=len(EXPERTS)) / steps if steps else None


def band_statistics(r: GoalRollout, context: np.ndarray) -> dict:
    """Per band: how often each expert has the largest weight, the mean weights, and the gait.

    Only steps in a band count (upright, not at the goal).  The gait is
    classified per segment (one robot's consecutive steps in the band, at least
    MIN_GAIT_SEGMENT_S long), not on the concatenation, whose joins would fake
    touchdowns; `gait_steps` counts the steps each verdict covers and `gait` is
    the verdict covering most ("none" when no segment is long enough)."""
    min_len = int(round(MIN_GAIT_SEGMENT_S / DT))
    out = {}
    for b, band in enumerate(BANDS):
        mask = context == b
        steps = int(mask.sum())
        weights = r.weights[mask]
        gait_steps = Counter()
        for n in range(mask.shape[1]):
            for start, stop in true_stretches(mask[:, n]):
                if stop - start >= min_len:
                    gait_steps[classify_gait(r.foot_contact[start:stop, n], DT).gait] += stop - start
        dominant = leading_fractions(r.weights, mask)
        out[band] = {
            "steps": steps,
            "dominant_fraction": None if dominant is None else dict(zip(EXPERTS, dominant.tolist())),
            "mean_weights": dict(zip(EXPERTS, weights.mean(axis=0).tolist())) if steps else None,
            "gait": gait_steps.most_common(1)[0][0] if gait_steps else "none",
            "gait_steps": dict(gait_steps),
            "reference_pattern": SWITCH_PATTERNS[b],
        }
    return out


def rollout_transitions(r: GoalRollout, falls: list[list[Fall]]) -> dict:
    """`evaluate.transitions.transition_statistics` of a rollout and its robots' falls."""
    return transition_statistics(r.weights, r.velocity, r.forward_speed, r.roll_deg, r.pitch_deg,
                                 [[f.onset for f in robot] for robot in falls])


# ---------------------------------------------------------------------- evaluation
def goal_batch(policy: MultiSkillPolicy, config: GoalConfig, episodes: int, seed: int, wrap: Wrap | None = None
               ) -> tuple[GoalRollout, dict[str, np.ndarray]]:
    """`episodes` deterministic episodes of `policy` in the goal task `config` (seed `seed`: the
    same goals and starts whatever the thresholds), and every objective per episode; `wrap(task)`
    may observe the task through sensors (`tasks.sensors.sensing`)."""
    task = GoalTask(config, num=episodes, seed=seed)
    task = wrap(task) if wrap is not None else task
    task.reset()
    totals = EpisodeTotals(task)
    return run_goal_episodes(policy, task, config.episode_steps, on_step=totals.add), totals.values()


def goal_reach(r: GoalRollout) -> tuple[np.ndarray, np.ndarray]:
    """(N,) whether each robot reached its goal, and when (s; NaN if not)."""
    hit = r.distance < GOAL_REACHED_M
    reached = hit.any(axis=0)
    return reached, np.where(reached, (hit.argmax(axis=0) + 1) * DT, np.nan)


def mean_time_to_goal(reached: np.ndarray, time_to_goal: np.ndarray) -> float | None:
    """The mean time to goal (s) over the episodes that reached it; None if none did."""
    return float(time_to_goal[reached].mean()) if reached.any() else None


BEARING_EDGES_DEG = (0.0, 45.0, 90.0, 135.0, 180.0)   # |bearing| off the initial heading
DISTANCE_EDGES_M = (0.0, 5.0, 10.0, 15.0)


def goals_by_bearing(r: GoalRollout, reached: np.ndarray, time_to_goal: np.ndarray, fell: np.ndarray) -> list[dict]:
    """Per cell of |bearing| bin x distance band of the episodes' drawn goals (BEARING_EDGES_DEG x
    DISTANCE_EDGES_M, bearing-major): its episodes, the fraction that reached the goal, their mean
    time to goal, and the fraction with a fall (`reached`, `time_to_goal`: `goal_reach`'s; `fell`:
    (N,) whether each episode had a fall).  A farther goal than the last edge counts in the last band."""
    bearing_bin = np.digitize(np.abs(r.goal_bearing_deg), BEARING_EDGES_DEG[1:-1])
    distance_bin = np.digitize(r.goal_distance, DISTANCE_EDGES_M[1:-1])
    cells = []
    for b in range(len(BEARING_EDGES_DEG) - 1):
        for d in range(len(DISTANCE_EDGES_M) - 1):
            cell = (bearing_bin == b) & (distance_bin == d)
            episodes = int(cell.sum())
            cells.append({"bearing_deg": list(BEARING_EDGES_DEG[b:b + 2]), "distance_m": list(DISTANCE_EDGES_M[d:d + 2]),
                          "episodes": episodes, "reach": float(reached[cell].mean()) if episodes else None,
                          "mean_time_s": mean_time_to_goal(reached[cell], time_to_goal[cell]),
                          "falls": float(fell[cell].mean()) if episodes else None})
    return cells


def evaluate_multiskill(policy: MultiSkillPolicy, episodes: int = 20, seed: int = 1_000_000, push: float = 0.0,
                        friction: float = 1.0, episode_steps: int | None = None,
                        thresholds: tuple[float | None, float | None] = (None, None), wrap: Wrap | None = None,
                        deployment: DeploymentConfig = NOMINAL) -> dict:
    """Deterministic goal-reaching episodes of `policy`, standing starts, as one batch of robots.

    The first batch draws goals from the training distribution (d ~ U(0, 15) m,
    theta ~ U(-180, 180) deg); every metric comes from it except
    `goal_reach_rate_front`, from a second batch (seed + 1) whose goals lie
    within FRONT_ANGLE_DEG of the initial heading, which separates "cannot
    turn" from "cannot run".  `transitions`: how smooth the first batch's gait
    changes are (`evaluate.transitions`).  `recovered_falls` counts only falls whose outcome
    the episode shows (the robot got up, or had its 3 s to).  `thresholds` (x1, x2), either
    None for the policy's own, move the switches of a gating network that observes them; `wrap`
    observes the tasks through sensors (`tasks.sensors.sensing`); `deployment`: the conditions
    drawn per episode (`tasks.deployment`)."""
    if episodes < 1:
        raise SkillswitchError(f"episodes must be >= 1, got {episodes}")
    overrides = {"friction": friction, "push_force": push, "deployment": deployment}
    if any(x is not None for x in thresholds):
        if not getattr(policy, "observes_thresholds", False):
            raise SkillswitchError(f"{policy.path}: its gating network does not observe the switch distances "
                                   "(trained without goal.observe_thresholds), so --x1/--x2 cannot move them")
        overrides.update({k: float(x) for k, x in zip(("x1", "x2"), thresholds) if x is not None})
    if episode_steps is not None:
        overrides["episode_steps"] = episode_steps
    config = evaluation_goal_config(policy, **overrides)
    rollout, objectives = goal_batch(policy, config, episodes, seed, wrap)
    front, _ = goal_batch(policy, dataclasses.replace(config, goal_angle_max_deg=FRONT_ANGLE_DEG), episodes, seed + 1, wrap)
    context, falls = step_contexts(rollout, config.x1, config.x2)
    reached, time_to_goal = goal_reach(rollout)
    fell = np.array([len(robot) > 0 for robot in falls])
    told = [f.recovered for robot in falls for f in robot if f.recovered is not None]
    return {
        "episodes": episodes,
        "seed": seed,
        "push_n": push,
        "friction": friction,
        "episode_s": config.episode_steps * DT,
        "x1": config.x1,
        "x2": config.x2,
        "goal_reach_rate": float(reached.mean()),
        "goal_reach_rate_front": float(goal_reach(front)[0].mean()),
        "mean_time_to_goal_s": mean_time_to_goal(reached, time_to_goal),
        "fall_rate": float(fell.mean()),
        "falls": sum(len(robot) for robot in falls),
        "recovered_falls": float(np.mean(told)) if told else None,
        "bands": band_statistics(rollout, context),
        "by_bearing": goals_by_bearing(rollout, reached, time_to_goal, fell),
        "transitions": rollout_transitions(rollout, falls),
        # per-episode means of every objective (tasks.objectives), on the first batch
        "objectives": {name: float(v.mean()) for name, v in objectives.items()},
    }


def format_by_bearing(cells: list[dict]) -> str:
    """The `by_bearing` of an evaluation as a table: one row per cell."""
    lines = ["per goal bearing (|deg| off the initial heading) and distance: episodes, reach, mean time to goal, falls",
             f"{'bearing':>9} {'distance':>8} {'episodes':>8} {'reach':>6} {'time_s':>6} {'falls':>6}"]
    for c in cells:
        number = ["-" if v is None else f"{v:.2f}" for v in (c["reach"], c["mean_time_s"], c["falls"])]
        lines.append(f"{'%g-%g' % tuple(c['bearing_deg']):>9} {'%g-%g' % tuple(c['distance_m']):>8} {c['episodes']:>8} "
                     + " ".join(f"{v:>6}" for v in number))
    return "\n".join(lines)


def format_bands(bands: dict) -> str:
    """The `bands` of an evaluation as a table: one row per band, one column per expert."""
    lines = ["per band and expert: fraction of the band's steps the expert has the largest weight / its mean weight",
             f"{'band':>8} {'steps':>6} {'gait':>7}  " + " ".join(f"{e:>9}" for e in EXPERTS)]
    for band in BANDS:
        b = bands[band]
        cells = ["-"] * len(EXPERTS) if not b["steps"] else [
            f"{b['dominant_fraction'][e]:.2f}/{b['mean_weights'][e]:.2f}" for e in EXPERTS]
        lines.append(f"{band:>8} {b['steps']:>6} {b['gait']:>7}  " + " ".join(f"{c:>9}" for c in cells))
    return "\n".join(lines)
