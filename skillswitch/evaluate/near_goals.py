"""Near goals in every direction, each in the time a trot needs to get there and back.

A ring probe: one robot per goal at distances NEAR_DISTANCES_M x bearings NEAR_BEARINGS_DEG off its
initial heading, standing starts, one 10 s episode each.  A goal counts as reached in time within
`2 d / v + 2` s, v the trot expert's target speed: enough to turn round on the spot and walk there.
A composite whose trot cannot slow down laps near goals abeam on its turning circle and reaches
them late or never (docs/experiments.md, "goals by bearing"), which the training distribution's
goals (d ~ U(0, 15) m) show in only a few episodes of a batch.
"""
from __future__ import annotations

import numpy as np

from skillswitch.evaluate.multiskill import Wrap, evaluation_goal_config, goal_reach, robot_falls, run_goal_episodes
from skillswitch.policies.multiskill import MultiSkillPolicy, SwitchingPolicy
from skillswitch.policies.saved import trained_task_config
from skillswitch.tasks.goal import GoalTask

NEAR_DISTANCES_M = (0.6, 0.8, 1.0, 1.5, 2.0, 3.0, 4.0)
NEAR_BEARINGS_DEG = tuple(range(-150, 181, 30))   # every 30 deg, 180 once


def time_allowed_s(distance_m, trot_speed: float) -> np.ndarray:
    """The time a near goal at `distance_m` may take: there and back at the trot's speed, plus 2 s."""
    return 2.0 * np.asarray(distance_m) / trot_speed + 2.0


def near_goal_probe(policy: MultiSkillPolicy | SwitchingPolicy, seed: int = 1_000_000, wrap: Wrap | None = None,
                    distances_m=NEAR_DISTANCES_M, bearings_deg=NEAR_BEARINGS_DEG, **overrides) -> dict:
    """The ring probe of `policy` (`overrides`: goal-task fields, e.g. deployment): reach, reach in
    time and falls over all goals, and per distance each bearing's time to goal (None: missed)."""
    trot_speed = trained_task_config(policy.experts["trot"]).target_speed
    distance, bearing = (x.ravel() for x in np.meshgrid(distances_m, bearings_deg, indexing="ij"))
    config = evaluation_goal_config(policy, **overrides)
    task = GoalTask(config, num=len(distance), seed=seed)
    task = wrap(task) if wrap is not None else task
    task.reset()
    s = task.sim.state
    heading = np.arctan2(s.base_rot[:, 1, 0], s.base_rot[:, 0, 0]) + np.deg2rad(bearing)
    for i in range(len(distance)):
        task.set_goal(i, s.base_pos[i, :2] + distance[i] * np.array([np.cos(heading[i]), np.sin(heading[i])]))
    r = run_goal_episodes(policy, task, config.episode_steps)
    reached, time_to_goal = goal_reach(r)
    allowed = time_allowed_s(distance, trot_speed)
    in_time = reached & (time_to_goal <= allowed)
    fell = np.array([len(robot_falls(r.fallen[:, n], r.tilt_deg[:, n], r.height[:, n])) > 0 for n in range(len(distance))])
    rows = []
    for d in distances_m:
        m = distance == d
        rows.append({"distance_m": d, "time_allowed_s": float(time_allowed_s(d, trot_speed)),
                     "reach": float(reached[m].mean()), "reach_in_time": float(in_time[m].mean()),
                     "time_s": [round(float(t), 2) if ok else None for ok, t in zip(reached[m], time_to_goal[m])]})
    return {"seed": seed, "goals": len(distance), "trot_speed": trot_speed, "bearings_deg": list(bearings_deg),
            "reach": float(reached.mean()), "reach_in_time": float(in_time.mean()), "falls": float(fell.mean()),
            "by_distance": rows}


def format_near_goals(probe: dict) -> str:
    """The probe as a table: a row per distance, a column per bearing (ok: in time; a time: late; --: missed)."""
    lines = [f"near goals: reach {probe['reach']:.3f}, in time {probe['reach_in_time']:.3f}, falls {probe['falls']:.3f} "
             f"({probe['goals']} goals; in time: 2 d / {probe['trot_speed']:g} + 2 s)",
             "distance  allowed | " + " ".join(f"{b:>5d}" for b in probe["bearings_deg"])]
    for row in probe["by_distance"]:
        cells = ["  -- " if t is None else ("   ok" if t <= row["time_allowed_s"] else f"{t:4.1f}s") for t in row["time_s"]]
        lines.append(f"{row['distance_m']:5.1f} m  {row['time_allowed_s']:5.1f} s | " + " ".join(cells))
    return "\n".join(lines)
