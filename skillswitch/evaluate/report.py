"""`skillswitch report`: ship a trained single skill as a small, self-describing folder.

The folder gets the policy (policy.npz + policy.json), the run's config.yaml,
eval.json (what `skillswitch eval --episodes N --json` prints), robustness.json
(the same under 50 N pushes, on friction 0.5 and, for a turning expert, turning
each way), the learning
curve, a footfall diagram and a short MP4 of one deterministic episode.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from skillswitch import jsonio
from skillswitch.errors import SkillswitchError
from skillswitch.npzio import write_text_atomic

# The skills issue's robustness bar: moderate pushes, and floor friction down to 0.5.
ROBUSTNESS_PUSH_N = 50.0
ROBUSTNESS_FRICTION = 0.5


def composites_using(expert_dir: Path) -> list[Path]:
    """The composites beside `expert_dir` (folders of its parent holding a multiskill.json) whose
    experts include it: `policies/multiskill` for `policies/trot`."""
    import json

    users = []
    for meta_path in sorted(expert_dir.resolve().parent.glob("*/multiskill.json")):
        try:
            refs = json.loads(meta_path.read_text()).get("experts") or {}
            paths = [(meta_path.parent / ref["path"]).resolve() for ref in refs.values()]
        except (OSError, ValueError, AttributeError, KeyError, TypeError):
            continue   # not a composite we can read: it depends on nothing we can name
        if expert_dir.resolve() in paths:
            users.append(meta_path.parent)
    return users


def check_destination(out: Path, incoming: dict[str, bytes], force: bool) -> None:
    """Refuse to replace a different policy in `out` (any of `incoming`'s files already there
    with other contents) unless `force`; the error names the composites that depend on it."""
    if force or not out.is_dir():
        return
    differing = [name for name, data in incoming.items() if (out / name).is_file() and (out / name).read_bytes() != data]
    if differing:
        users = composites_using(out)
        depends = f"; {', '.join(map(str, users))} depend{'s' if len(users) == 1 else ''} on it" if users else ""
        raise SkillswitchError(f"{out} already holds another policy ({', '.join(differing)} differ){depends}; "
                               "pass --force to replace it or choose another --out")


def _episode(env, policy, seconds: float):
    """One deterministic episode of one robot (seed 2000000), up to `seconds`: its footfalls,
    the reference pattern and the rendered frames."""
    from skillswitch.tasks.runner import run

    env.reset(seed=2_000_000)
    contacts, desired, frames = [], [], []

    def record(step) -> None:
        desired.append(step.info.get("desired_contact", np.zeros((1, 4), bool))[0].copy())
        contacts.append(step.state.foot_contact[0].copy())
        frames.append(env.render())

    run(env.task, lambda obs, t: policy(obs), int(seconds * env.metadata["render_fps"]), on_step=record,
        stop_when_done=True)
    return np.array(contacts), np.array(desired), frames


def skill_report(skill: str, run: str | Path, out: str | Path, episodes: int = 20, video_s: float = 8.0,
                 force: bool = False) -> dict:
    from skillswitch.evaluate.figures import footfall_diagram, learning_curve, write_video
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import BEHAVIOUR_FILES, check_compatible, load_policy
    from skillswitch.tasks import SkillTask, TaskEnv

    run, out = Path(run), Path(out)
    missing = [name for name in (*BEHAVIOUR_FILES, "config.yaml") if not (run / name).is_file()]
    if missing:
        raise SkillswitchError(f"no trained policy in {run} ({', '.join(missing)} missing)")
    check_compatible(load_policy(run), skill)   # a broken or mismatched policy is refused before anything is copied
    check_destination(out, {name: (run / name).read_bytes() for name in BEHAVIOUR_FILES}, force)
    out.mkdir(parents=True, exist_ok=True)
    for name in (*BEHAVIOUR_FILES, "config.yaml"):
        if (run / name).resolve() != (out / name).resolve():
            shutil.copyfile(run / name, out / name)
    policy = load_policy(out)
    config = evaluation_config(policy, skill)
    result = evaluate(config, policy.act, episodes=episodes)
    result["policy"] = str(out)
    write_text_atomic(out / "eval.json", jsonio.dumps(result, indent=2) + "\n")
    robustness = {f"push_{ROBUSTNESS_PUSH_N:.0f}n": evaluate(evaluation_config(policy, skill, push=ROBUSTNESS_PUSH_N),
                                                              policy.act, episodes=episodes),
                  f"friction_{ROBUSTNESS_FRICTION}": evaluate(evaluation_config(policy, skill, friction=ROBUSTNESS_FRICTION),
                                                              policy.act, episodes=episodes)}
    trained_range = policy.yaw_rate_command_range
    if trained_range is not None:  # a turning expert: half its trained turn rate, each way
        for rate in (0.5 * trained_range[0], 0.5 * trained_range[1]):
            robustness[f"yaw_rate_{rate:+.2f}"] = evaluate(evaluation_config(policy, skill, yaw_rate=rate), policy.act,
                                                           episodes=episodes)
    write_text_atomic(out / "robustness.json", jsonio.dumps(robustness, indent=2) + "\n")
    if (run / "metrics.jsonl").is_file():
        learning_curve(run / "metrics.jsonl", out / "learning_curve.png", title=f"{skill}")
    env = TaskEnv(SkillTask(config), render_mode="rgb_array", width=480, height=360)
    contact, desired, frames = _episode(env, policy.act, video_s)
    env.close()
    footfall_diagram(contact, out / "footfalls.png", title=f"{skill}: footfalls of one deterministic episode",
                     desired=desired if config.gait else None)
    write_video(frames, out / "video.mp4")
    return result
