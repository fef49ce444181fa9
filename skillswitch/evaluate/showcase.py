"""The multi-skill showcase: the paper's claim in one run, as its figures and a video.

`showcase_run` runs one robot towards a goal that jumps farther ahead every few seconds, so it
passes through every distance band, and knocks it over once.  `showcase_figure` (speed, expert
weights, distance bands, roll and pitch), `weight_bars_figure` (the weights at a recovery, trot,
bound and gallop moment) and `showcase_video` show it (`skillswitch ship multiskill`, `skillswitch
report`).
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from skillswitch.evaluate.multiskill import (CONTEXTS, Wrap, true_stretches, evaluation_goal_config, run_goal_episodes,
                                             step_contexts)
from skillswitch.evaluate.rollout import DT
from skillswitch.evaluate.transitions import robot_transitions
from skillswitch.policies.multiskill import MultiSkillPolicy
from skillswitch.tasks.goal import BANDS, EXPERTS, SWITCH_PATTERNS, GoalTask
from skillswitch.tasks.runner import Step

EXPERT_COLORS = {"recovery": "tab:red", "trot": "tab:blue", "pace": "tab:purple", "bound": "tab:orange",
                 "gallop": "tab:green"}


def _heading(s) -> np.ndarray:
    """(N, 2) unit vector of each trunk's heading on the floor plane."""
    h = s.base_rot[:, :2, 0]
    return h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-9)


def showcase_run(policy: MultiSkillPolicy, seed: int = 0, seconds: float = 20.0,
                 goals_ahead_m: tuple[float, ...] = (1.0, 3.0, 6.0, 10.0, 15.0),
                 fall_push_n: float = 350.0, fall_push_s: float = 0.2, wrap: Wrap | None = None,
                 on_step: Callable[[Step], None] | None = None) -> dict:
    """One robot, one goal that jumps away: every `seconds / len(goals_ahead_m)` s the goal is
    put `goals_ahead_m[k]` m ahead of the robot along its initial heading, so the run passes
    through the near, mid and far bands; halfway through, a sideways push of `fall_push_n` N
    for `fall_push_s` s knocks it over, so recovery is on show too.

    Returns per-step arrays (the step's record is at `time`, the end of the step): time,
    forward_speed, roll_deg, pitch_deg, distance, weights (T, 5), foot_contact (T, 4), qpos (T, nq),
    goal_xy (T, 2), fallen, context (CONTEXTS names); and fall_onsets (the steps its falls began),
    transitions (its gait changes, `evaluate.transitions.Transition`), x1, x2, push_time_s,
    fall_push_n, experts.  `wrap` and `on_step`: see `goal_batch` and `run_goal_episodes`."""
    config = evaluation_goal_config(policy)
    task = GoalTask(config, num=1, seed=seed)
    task = wrap(task) if wrap is not None else task
    task.reset()
    steps = max(1, int(round(seconds / DT)))
    forward = _heading(task.sim.state)[0]
    jumps = {int(round(k * steps / len(goals_ahead_m))): d for k, d in enumerate(goals_ahead_m)}
    push_step = steps // 2

    def schedule(task: GoalTask, t: int) -> None:
        s = task.sim.state
        if t in jumps:
            task.set_goal(0, s.base_pos[0, :2] + jumps[t] * forward)
        if t == push_step:
            h = _heading(s)[0]
            task.sim.push(0, fall_push_n * np.array([-h[1], h[0], 0.0]), fall_push_s)

    r = run_goal_episodes(policy, task, steps, before_step=schedule, record_qpos=True, on_step=on_step)
    context, falls = step_contexts(r, config.x1, config.x2)
    onsets = [f.onset for f in falls[0]]
    return {
        "time": (np.arange(steps) + 1) * DT,
        "forward_speed": r.forward_speed[:, 0],
        "roll_deg": r.roll_deg[:, 0],
        "pitch_deg": r.pitch_deg[:, 0],
        "fall_onsets": onsets,
        "transitions": robot_transitions(r.weights[:, 0].argmax(axis=1), r.velocity[:, 0], r.forward_speed[:, 0],
                                         r.roll_deg[:, 0], r.pitch_deg[:, 0], onsets),
        "distance": r.distance[:, 0],
        "weights": r.weights[:, 0],
        "foot_contact": r.foot_contact[:, 0],
        "qpos": r.qpos[:, 0],
        "goal_xy": r.goal_xy[:, 0],
        "fallen": r.fallen[:, 0],
        "context": np.asarray(CONTEXTS)[context[:, 0]],
        "x1": config.x1,
        "x2": config.x2,
        "push_time_s": push_step * DT,
        "fall_push_n": fall_push_n,
        "experts": EXPERTS,
    }


# (expert, the context that is its moment): recovery while down, each gait in its band
MOMENTS = (("recovery", "down"), ("trot", "near"), ("bound", "mid"), ("gallop", "far"))


def showcase_moments(run: dict) -> list[tuple[str, str, int | None]]:
    """(expert, context, step) for each of MOMENTS: the middle step of the run's longest stretch
    in that context, a representative moment rather than the one that flatters the gating
    network most; None where the run never was in that context."""
    out = []
    for expert, context in MOMENTS:
        runs = true_stretches(run["context"] == context)
        if runs:
            start, stop = max(runs, key=lambda ab: ab[1] - ab[0])
            out.append((expert, context, (start + stop - 1) // 2))
        else:
            out.append((expert, context, None))
    return out


def _shade_down(ax, run: dict) -> None:
    for k, (start, stop) in enumerate(true_stretches(run["context"] == "down")):
        ax.axvspan(run["time"][start] - DT, run["time"][stop - 1], color="0.6", alpha=0.3, lw=0,
                   label="down (fall until upright)" if k == 0 else None)
    ax.axvline(run["push_time_s"], color="k", ls="--", lw=1, label=f"push {run['fall_push_n']:.0f} N")


def showcase_figure(run: dict, png, title: str = "multi-skill showcase") -> Path:
    """Forward speed, expert weights, distance to the goal, and roll and pitch over the showcase
    run, with the distance bands shaded, the forced fall (down until upright) shaded and each gait
    change marked: the paper's speed / weights figure.  Also draws the baseline's run."""
    from skillswitch.evaluate.figures import _pyplot, save_figure

    plt = _pyplot()
    t = run["time"]
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    axes[0].plot(t, run["forward_speed"], color="k", lw=1)
    axes[0].set_ylabel("forward speed, m/s")
    for k, name in enumerate(EXPERTS):
        axes[1].plot(t, run["weights"][:, k], color=EXPERT_COLORS[name], lw=1.2, label=name)
    axes[1].set_ylabel("expert weight")
    axes[1].set_ylim(-0.02, 1.02)
    top = max(float(np.max(run["distance"])), run["x2"]) * 1.05
    for (low, high), band, pattern in zip(((0, run["x1"]), (run["x1"], run["x2"]), (run["x2"], top)), BANDS,
                                          SWITCH_PATTERNS):
        axes[2].axhspan(low, high, color=EXPERT_COLORS[pattern], alpha=0.12, lw=0, label=f"{band} ({pattern} reference)")
    axes[2].plot(t, run["distance"], color="k", lw=1.2)
    axes[2].set_ylim(0, top)
    axes[2].set_ylabel("distance to goal, m")
    axes[3].plot(t, run["roll_deg"], color="tab:cyan", lw=1, label="roll")
    axes[3].plot(t, run["pitch_deg"], color="tab:brown", lw=1, label="pitch")
    axes[3].set_ylabel("trunk angle, deg")
    axes[3].set_ylim(-60, 60)
    axes[3].set_xlabel("time, s")
    for ax in axes:
        _shade_down(ax, run)
        for k, change in enumerate(run["transitions"]):
            ax.axvline(t[change.step] - DT, color="tab:pink", lw=1, ls=":",
                       label="gait change" if k == 0 and ax is axes[3] else None)
        ax.grid(alpha=0.3)
    axes[3].set_xlim(0, t[-1])
    axes[1].legend(fontsize=8, ncol=7, loc="upper center", bbox_to_anchor=(0.5, 1.18))
    axes[2].legend(fontsize=8, loc="upper left")
    axes[0].legend(fontsize=8, loc="upper left")
    axes[3].legend(fontsize=8, loc="lower left", ncol=4)
    axes[0].set_title(f"{title}: goal jumps away, forced fall  (x1 = {run['x1']:.2f} m, x2 = {run['x2']:.2f} m)",
                      pad=28)
    return save_figure(fig, png)


def weight_bars_figure(run: dict, png) -> Path:
    """The five expert weights at a recovery, a trot, a bound and a gallop moment of the
    showcase run (see `showcase_moments`): the paper's weight bar charts."""
    from skillswitch.evaluate.figures import _pyplot, save_figure

    plt = _pyplot()
    moments = showcase_moments(run)
    fig, axes = plt.subplots(1, len(moments), figsize=(3.2 * len(moments), 3.4), sharey=True)
    x = np.arange(len(EXPERTS))
    for ax, (expert, context, step) in zip(axes, moments):
        ax.set_xticks(x, EXPERTS, rotation=45, fontsize=8)
        ax.set_ylim(0, 1)
        ax.grid(axis="y", alpha=0.3)
        if step is None:
            ax.set_title(f"{expert} moment\n(never {context} in this run)", fontsize=9)
            continue
        ax.bar(x, run["weights"][step], color=[EXPERT_COLORS[e] for e in EXPERTS])
        ax.set_title(f"{expert} moment: {context}\nt = {run['time'][step]:.1f} s, d = {run['distance'][step]:.1f} m",
                     fontsize=9)
    axes[0].set_ylabel("expert weight")
    return save_figure(fig, png)


def showcase_video(run: dict, mp4, width: int = 640, height: int = 480, draft: bool = False) -> Path:
    """MP4 of the showcase run from the tracking camera, the goal as a red ball (`draft`: see
    `figures.render_qpos`)."""
    from skillswitch.evaluate.figures import render_qpos, write_video

    radius = 0.08
    goal = np.concatenate((run["goal_xy"], np.full((len(run["goal_xy"]), 1), radius)), axis=1)
    return write_video(render_qpos(run["qpos"], width, height, marker_xyz=goal, marker_radius=radius, draft=draft),
                       mp4)
