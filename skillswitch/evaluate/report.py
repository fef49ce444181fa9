"""`skillswitch report`: ship a trained single skill as a small, self-describing folder.

The folder gets the policy (policy.npz + policy.json), the run's config.yaml,
eval.json (what `skillswitch eval --episodes N --json` prints), robustness.json
(the same under 50 N pushes, on friction 0.5 and, for a turning expert, turning
each way), the learning
curve, a footfall diagram and a short MP4 of one deterministic episode.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError

# The skills issue's robustness bar: moderate pushes, and floor friction down to 0.5.
ROBUSTNESS_PUSH_N = 50.0
ROBUSTNESS_FRICTION = 0.5


def _episode(env, policy, seconds: float, render: bool):
    obs, _ = env.reset(seed=2_000_000)
    contacts, desired, frames = [], [], []
    for _ in range(int(seconds * env.metadata["render_fps"])):
        desired.append(env.task.desired_contact[0].copy())
        obs, _, terminated, truncated, _ = env.step(policy(obs[None])[0])
        contacts.append(env.task.sim.state.foot_contact[0].copy())
        if render:
            frames.append(env.render())
        if terminated or truncated:
            break
    return np.array(contacts), np.array(desired), frames


def skill_report(skill: str, run: str | Path, out: str | Path, episodes: int = 20, video_s: float = 8.0) -> dict:
    from skillswitch.evaluate.figures import footfall_diagram, learning_curve, write_video
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import load_policy
    from skillswitch.tasks import SkillEnv

    run, out = Path(run), Path(out)
    if not (run / "policy.json").is_file():
        raise SkillswitchError(f"no trained policy in {run} (policy.json missing)")
    out.mkdir(parents=True, exist_ok=True)
    for name in ("policy.npz", "policy.json", "config.yaml"):
        if (run / name).resolve() != (out / name).resolve():
            shutil.copyfile(run / name, out / name)
    policy = load_policy(out)
    config = evaluation_config(policy, skill)
    result = evaluate(config, policy.act, episodes=episodes)
    result["policy"] = str(out)
    (out / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
    robustness = {f"push_{ROBUSTNESS_PUSH_N:.0f}n": evaluate(evaluation_config(policy, skill, push=ROBUSTNESS_PUSH_N),
                                                              policy.act, episodes=episodes),
                  f"friction_{ROBUSTNESS_FRICTION}": evaluate(evaluation_config(policy, skill, friction=ROBUSTNESS_FRICTION),
                                                              policy.act, episodes=episodes)}
    trained_range = policy.yaw_rate_command_range
    if trained_range is not None:  # a turning expert: half its trained turn rate, each way
        for rate in (0.5 * trained_range[0], 0.5 * trained_range[1]):
            robustness[f"yaw_rate_{rate:+.2f}"] = evaluate(evaluation_config(policy, skill, yaw_rate=rate), policy.act,
                                                           episodes=episodes)
    (out / "robustness.json").write_text(json.dumps(robustness, indent=2) + "\n")
    if (run / "metrics.jsonl").is_file():
        learning_curve(run / "metrics.jsonl", out / "learning_curve.png", title=f"{skill}")
    env = SkillEnv(config, render_mode="rgb_array", width=480, height=360)
    contact, desired, frames = _episode(env, policy.act, video_s, render=True)
    env.close()
    footfall_diagram(contact, out / "footfalls.png", title=f"{skill}: footfalls of one deterministic episode",
                     desired=desired if config.gait else None)
    write_video(frames, out / "video.mp4")
    return result
