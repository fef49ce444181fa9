"""`skillswitch ship`: a trained policy as a small, self-describing folder, and a finished pipeline run into policies/.

`ship_policy(kind, run, dest)` ships one policy of any kind from its training run, checked by loading it
before anything is copied, and evaluated as it lies in `dest` (what ships is what is evaluated):

  an expert (kind: its skill)  policy.npz + policy.json, config.yaml, eval.json (`skillswitch eval SKILL
                               --json`), robustness.json (the same under 50 N pushes, on friction 0.5 and,
                               for a turning expert, turning each way), learning_curve.png, footfalls.png
                               and video.mp4 of one deterministic episode (none with a video length of 0);
  multiskill                   gating.npz + multiskill.json (expert paths rewritten relative to `dest`,
                               hashes kept), config.yaml, cma_history.json and cma_es.png, eval.json,
                               learning_curve.png, and from a showcase run (a goal jumping away, one forced
                               fall) showcase.png, weight_bars.png, footfalls.png and video.mp4 (none with a
                               showcase length of 0);
  estimator                    estimator.npz + estimator.json, config.yaml, eval.json and estimate.png,
                               both with the default sensor noise (the readings a deployed estimator gets).

A `dest` that holds a different policy is replaced only with `force`.  `skillswitch pipeline` ships every
stage with it.  `ship_pipeline_run(run, dest)` then copies the policies of a finished pipeline run into
`dest` (policies/), each naming the run.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import yaml

from skillswitch import jsonio
from skillswitch.errors import SkillswitchError
from skillswitch.npzio import write_text_atomic
from skillswitch.tasks.config import TASK_NAMES

SHIP_KINDS = (*TASK_NAMES, "multiskill", "estimator")
# The skills issue's robustness bar: moderate pushes, and floor friction down to 0.5.
ROBUSTNESS_PUSH_N = 50.0
ROBUSTNESS_FRICTION = 0.5
# the files of one episode's media: an expert's deterministic episode, the composite's showcase run
EXPERT_EPISODE_MEDIA = ("footfalls.png", "video.mp4")
SHOWCASE_MEDIA = ("showcase.png", "weight_bars.png", "footfalls.png", "video.mp4")
# what `skillswitch train-multiskill` logs to metrics.jsonl, per epoch
MULTISKILL_CURVES = (("episode/return", "episode return"), ("goal/distance", "mean distance to the goal, m"),
                     ("goal/within_0.5m", "fraction of steps within 0.5 m of the goal"),
                     ("goal/forward_speed", "forward speed, m/s"))


def ship_policy(kind: str, run: str | os.PathLike, dest: str | os.PathLike, *, episodes: int = 20,
                force: bool = False, **options) -> dict:
    """Ship the policy trained in `run` into `dest`; returns what its eval.json holds.

    `kind`: a skill (recovery, trot, pace, bound, gallop), multiskill or estimator.  `options`, by kind:
    an expert's `video_s` (video length, default 8 s; 0: no episode media); the composite's `showcase_s`
    (default 20 s; 0: no showcase),
    `video_size` (default (640, 480)) and `episode_steps` (its evaluation's episode length, default the
    task's); the estimator's `experts` (the folder of the five experts and multiskill/ whose episodes it
    is evaluated on, default `dest`'s parent)."""
    shippers = {"multiskill": _ship_multiskill, "estimator": _ship_estimator}
    if kind not in SHIP_KINDS:
        raise SkillswitchError(f"unknown policy kind {kind!r}; valid: {', '.join(SHIP_KINDS)}")
    run, dest = Path(run), Path(dest)
    if kind in shippers:
        return shippers[kind](run, dest, episodes, force, **options)
    return _ship_expert(kind, run, dest, episodes, force, **options)


# ---------------------------------------------------------------- the destination
def composites_using(expert_dir: Path) -> list[Path]:
    """The composites beside `expert_dir` (folders of its parent holding a multiskill.json) whose
    experts include it: `policies/multiskill` for `policies/trot`."""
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


def _prepare(run: Path, out: Path, required: tuple[str, ...], what: str, load, behaviour: tuple[str, ...],
             force: bool):
    """Check `run` holds every `required` file, `load` it (a broken or mismatched policy is refused
    before anything is copied) and that `out` may take its `behaviour` files; create `out`.  Returns
    what `load` returned."""
    missing = [name for name in required if not (run / name).is_file()]
    if missing:
        raise SkillswitchError(f"no {what} in {run} ({', '.join(missing)} missing)")
    loaded = load(run)
    check_destination(out, {name: (run / name).read_bytes() for name in behaviour}, force)
    out.mkdir(parents=True, exist_ok=True)
    return loaded


def _copy(run: Path, out: Path, names) -> None:
    """Copy those of `names` that `run` holds into `out` (a file already in place stays)."""
    for name in names:
        if (run / name).is_file() and (run / name).resolve() != (out / name).resolve():
            shutil.copyfile(run / name, out / name)


def _remove(out: Path, names) -> None:
    """Remove those of `names` that `out` holds: media a policy ships without must not be an older one's."""
    for name in names:
        (out / name).unlink(missing_ok=True)


def _write_json(path: Path, result: dict) -> None:
    write_text_atomic(path, jsonio.dumps(result, indent=2) + "\n")


# ---------------------------------------------------------------- the three kinds
def _ship_expert(skill: str, run: Path, out: Path, episodes: int, force: bool, video_s: float = 8.0) -> dict:
    from skillswitch.evaluate.figures import learning_curve
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import BEHAVIOUR_FILES, check_compatible, load_policy

    required = (*BEHAVIOUR_FILES, "config.yaml")
    _prepare(run, out, required, "trained policy", lambda r: check_compatible(load_policy(r), skill), BEHAVIOUR_FILES,
             force)
    _copy(run, out, required)
    policy = load_policy(out)
    result = evaluate(evaluation_config(policy, skill), policy.act, episodes=episodes)
    result["policy"] = str(out)
    _write_json(out / "eval.json", result)
    _write_json(out / "robustness.json", _robustness(policy, skill, episodes))
    if (run / "metrics.jsonl").is_file():
        learning_curve(run / "metrics.jsonl", out / "learning_curve.png", title=skill)
    if video_s > 0:
        _expert_episode_media(policy, skill, out, video_s)
    else:
        _remove(out, EXPERT_EPISODE_MEDIA)
    return result


def _robustness(policy, skill: str, episodes: int) -> dict:
    """The expert's evaluation under pushes, on low friction and, for a turning expert, at half its
    trained turn rate each way."""
    from skillswitch.evaluate.rollout import evaluate, evaluation_config

    settings = {f"push_{ROBUSTNESS_PUSH_N:.0f}n": {"push": ROBUSTNESS_PUSH_N},
                f"friction_{ROBUSTNESS_FRICTION}": {"friction": ROBUSTNESS_FRICTION}}
    if policy.yaw_rate_command_range is not None:
        for rate in (0.5 * policy.yaw_rate_command_range[0], 0.5 * policy.yaw_rate_command_range[1]):
            settings[f"yaw_rate_{rate:+.2f}"] = {"yaw_rate": rate}
    return {name: evaluate(evaluation_config(policy, skill, **s), policy.act, episodes=episodes)
            for name, s in settings.items()}


def _expert_episode_media(policy, skill: str, out: Path, seconds: float) -> None:
    """footfalls.png and video.mp4 of one deterministic episode of one robot (seed 2000000)."""
    import numpy as np

    from skillswitch.evaluate.figures import footfall_diagram, write_video
    from skillswitch.evaluate.rollout import evaluation_config
    from skillswitch.tasks import SkillTask, TaskEnv
    from skillswitch.tasks.runner import run

    config = evaluation_config(policy, skill)
    env = TaskEnv(SkillTask(config), render_mode="rgb_array", width=480, height=360)
    env.reset(seed=2_000_000)
    contacts, desired, frames = [], [], []

    def record(step) -> None:
        desired.append(step.info.get("desired_contact", np.zeros((1, 4), bool))[0].copy())
        contacts.append(step.state.foot_contact[0].copy())
        frames.append(env.render())

    run(env.task, lambda obs, t: policy.act(obs), int(seconds * env.metadata["render_fps"]), on_step=record,
        stop_when_done=True)
    env.close()
    footfall_diagram(np.array(contacts), out / "footfalls.png", title=f"{skill}: footfalls of one deterministic episode",
                     desired=np.array(desired) if config.gait else None)
    write_video(frames, out / "video.mp4")


def _ship_multiskill(run: Path, out: Path, episodes: int, force: bool, showcase_s: float = 20.0,
                     video_size: tuple[int, int] = (640, 480), episode_steps: int | None = None) -> dict:
    from skillswitch.evaluate.figures import footfall_diagram, learning_curve, plot_history
    from skillswitch.evaluate.multiskill import evaluate_multiskill
    from skillswitch.evaluate.showcase import showcase_figure, showcase_run, showcase_video, weight_bars_figure
    from skillswitch.learn.switching import HISTORY_FILE
    from skillswitch.policies.multiskill import load_multiskill, save_multiskill

    policy = _prepare(run, out, ("gating.npz", "multiskill.json", "config.yaml"), "multi-skill run", load_multiskill,
                      ("gating.npz",), force)
    save_multiskill(out, policy.gating, policy.experts,
                    {k: v for k, v in policy.metadata.items() if k not in ("format", "experts")})
    _copy(run, out, ("config.yaml", HISTORY_FILE))
    policy = load_multiskill(out)
    result = evaluate_multiskill(policy, episodes=episodes, episode_steps=episode_steps)
    result["policy"] = str(out)
    _write_json(out / "eval.json", result)
    if (out / HISTORY_FILE).is_file():
        plot_history(out / HISTORY_FILE, out / "cma_es.png")
    if (run / "metrics.jsonl").is_file():
        learning_curve(run / "metrics.jsonl", out / "learning_curve.png", title="multiskill", panels=MULTISKILL_CURVES)
    if showcase_s <= 0:
        _remove(out, SHOWCASE_MEDIA)
        return result
    show = showcase_run(policy, seconds=showcase_s)
    showcase_figure(show, out / "showcase.png")
    weight_bars_figure(show, out / "weight_bars.png")
    footfall_diagram(show["foot_contact"], out / "footfalls.png", title="multiskill showcase: footfalls")
    showcase_video(show, out / "video.mp4", *video_size)
    return result


def _ship_estimator(run: Path, out: Path, episodes: int, force: bool, experts: str | os.PathLike | None = None) -> dict:
    from skillswitch.evaluate.estimator import estimator_figure, evaluate_estimator
    from skillswitch.policies.estimator import load_estimator
    from skillswitch.tasks.sensors import DEFAULT_NOISE

    files = ("estimator.npz", "estimator.json", "config.yaml")
    _prepare(run, out, files, "trained estimator", load_estimator, ("estimator.npz",), force)
    _copy(run, out, files)
    experts = Path(experts) if experts is not None else out.parent
    estimator = load_estimator(out)
    result = evaluate_estimator(estimator, experts, episodes=episodes, sensors=DEFAULT_NOISE)
    _write_json(out / "eval.json", result)
    estimator_figure(estimator, experts, out / "estimate.png", sensors=DEFAULT_NOISE)
    return result


# ---------------------------------------------------------------- a finished pipeline run
# the file of each policy folder that says what it is, and which stage of the run made it
POLICY_METADATA = ("policy.json", "multiskill.json", "estimator.json")


def _shipped_stage(name: str) -> str:
    return name if name in ("multiskill", "estimator") else f"expert/{name}"


def _file_hashes(folder: Path, names) -> dict[str, str]:
    return {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in names}


def _repinned(stored: dict[str, str], name: str, shipped: dict[str, tuple[Path, Path]], where: Path) -> dict[str, str]:
    """`stored` (file -> sha256 of the run's policy `name`) as the hashes of that policy's stamped copy;
    `shipped` maps each policy stamped so far to (its folder in the run, its stamped copy)."""
    if name not in shipped or _file_hashes(shipped[name][0], stored) != stored:
        raise SkillswitchError(f"{where}: {name!r} is not the run's {name} it was built on")
    return _file_hashes(shipped[name][1], stored)


def _stamped(folder: Path, metadata: str, stamp: dict, shipped: dict[str, tuple[Path, Path]]) -> None:
    """Write `stamp` into `folder`/`metadata` as its `pipeline` entry.  Every hash the policy's files
    keep of another policy of the run (a composite's experts, in multiskill.json and its training
    config.yaml; the estimator's training policies) then follows that policy's stamped copy, as
    `shipped` (see `_repinned`) has it: only the stamp differs, and the hash must say so."""
    path = folder / metadata
    meta = json.loads(path.read_text())
    meta["pipeline"] = stamp
    for name, ref in meta.get("experts", {}).items():   # multiskill.json
        ref["path"], ref["sha256"] = f"../{name}", _repinned(ref["sha256"], name, shipped, path)
    for name, ref in meta.get("data", {}).get("policies", {}).items():   # estimator.json
        ref["sha256"] = _repinned(ref["sha256"], name, shipped, path)
    write_text_atomic(path, json.dumps(meta, indent=2))
    config = folder / "config.yaml"
    saved = yaml.safe_load(config.read_text()) if metadata == "multiskill.json" else None
    if saved is not None and "expert_sha256" in saved:
        saved["expert_sha256"] = {name: _repinned(digests, name, shipped, config)
                                  for name, digests in saved["expert_sha256"].items()}
        write_text_atomic(config, yaml.safe_dump(saved, sort_keys=False))


def _finished_run_policies(run: Path) -> tuple[dict, list[tuple[Path, str, str]]]:
    """The record of the finished pipeline run in `run` and, per policy folder it shipped, (the folder,
    its stage, its metadata file); a run not finished or not whole is a one-line error."""
    from skillswitch.pipeline import read_record

    record = read_record(run)
    unfinished = [f"{row['name']} ({row['status']})" for row in record["stages"] if row["status"] != "done"]
    if unfinished:
        raise SkillswitchError(f"{run} is not finished: {', '.join(unfinished)}; only a finished run ships "
                               f"(`skillswitch pipeline --out {run} --resume`)")
    stages = {row["name"] for row in record["stages"]}
    source = run / "policies"
    folders = sorted(p for p in source.iterdir() if p.is_dir()) if source.is_dir() else []
    if not folders:
        raise SkillswitchError(f"{source} holds no policy to ship")
    policies = []
    for folder in folders:
        stage = _shipped_stage(folder.name)
        metadata = [m for m in POLICY_METADATA if (folder / m).is_file()]
        if stage not in stages or len(metadata) != 1:
            raise SkillswitchError(f"{folder} is not a policy of a stage of {run} (stage {stage!r}, metadata files "
                                   f"{metadata})")
        policies.append((folder, stage, metadata[0]))
    # the experts first, then the composite, then the estimator: each keeps hashes of those before it
    policies.sort(key=lambda p: POLICY_METADATA.index(p[2]))
    return record, policies


def ship_pipeline_run(run: str | os.PathLike, dest: str | os.PathLike = "policies") -> list[str]:
    """Copy every policy of the finished pipeline run in `run` (DIR/policies/*) into `dest`, each
    folder replacing its namesake whole, each policy's metadata naming the run (`pipeline`: run,
    commit, stage and the stage's fingerprint; the composite's expert hashes follow), and the run's
    record to `dest`/pipeline.json.  Returns the folders shipped.  Nothing in `dest` changes unless
    every stage of the run is done and every policy folder is whole."""
    from skillswitch.pipeline import RECORD

    run, dest = Path(run), Path(dest)
    record, policies = _finished_run_policies(run)
    rows = {row["name"]: row for row in record["stages"]}
    staged = {folder.name: dest / f".{folder.name}.shipping" for folder, _, _ in policies}
    shipped: dict[str, tuple[Path, Path]] = {}
    dest.mkdir(parents=True, exist_ok=True)
    try:
        for folder, stage, metadata in policies:
            if staged[folder.name].exists():   # left by an interrupted ship
                shutil.rmtree(staged[folder.name])
            shutil.copytree(folder, staged[folder.name])
            stamp = {"run": record["run"], "commit": record.get("commit"), "stage": stage,
                     "stage_config_sha256": rows[stage].get("config_sha256")}
            _stamped(staged[folder.name], metadata, stamp, shipped)
            shipped[folder.name] = (folder, staged[folder.name])
    except BaseException:
        for path in staged.values():
            shutil.rmtree(path, ignore_errors=True)
        raise
    for name, path in staged.items():
        target, old = dest / name, dest / f".{name}.old"
        if old.exists():
            shutil.rmtree(old)
        if target.exists():
            target.rename(old)
        path.rename(target)
        if old.exists():
            shutil.rmtree(old)
    write_text_atomic(dest / RECORD, jsonio.dumps(record, indent=1) + "\n")
    return list(staged)


__all__ = ["SHIP_KINDS", "check_destination", "composites_using", "ship_pipeline_run", "ship_policy"]
