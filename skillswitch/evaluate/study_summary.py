"""`skillswitch study summary`: every finished seed of a study evaluated afresh, and the statistics over seeds.

Each finished seed (every stage of its pipeline done) is evaluated on seeds no
training used (`SummarySettings.seed` and the next two), with the project's own
evaluations: each expert in its own task (`evaluate.rollout.evaluate`), the
composite and the rule-switched baseline on the same goal episodes of the goal
task's 10 s (`evaluate.multiskill.evaluate_multiskill`), the discovered (x1, x2)
against (2, 5) on the same further episodes (`evaluate.sweep.sweep_thresholds`:
the advantage in paired standard errors, signed so that better is positive),
the estimator (`evaluate.estimator.evaluate_estimator`, with the sensors it was
trained with), and each stage's wall-clock from the run's pipeline.json.  A
seed's evaluation is cached in DIR/seed-S/summary-eval.json, keyed by the
settings and the run's stage fingerprints, so a rerun evaluates nothing new.

Over the seeds, per metric: the per-seed values, their mean, IQM and 95%
stratified-bootstrap intervals (`evaluate.statistics`, with rliable); per bar
(`evaluate.bars`) its pass or fail on each seed.  DIR/study-summary.json holds
it all, DIR/study.png plots it.
"""
from __future__ import annotations

import dataclasses
import datetime
import json
import math
import time
from pathlib import Path

from skillswitch import jsonio
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.bars import BARS, COMPOSITE_FALLS_MAX, GOALS_AHEAD_MIN, GOALS_ALL_MIN, RECOVERY_RATE_MIN
from skillswitch.evaluate.statistics import episodes_for_half_width, rliable_modules, summarize
from skillswitch.npzio import write_text_atomic
from skillswitch.pipeline import read_record
from skillswitch.study import read_study, seed_row, seed_run
from skillswitch.tasks.goal import BANDS, EXPERTS, SWITCH_PATTERNS, GoalConfig

SEED_EVALUATION = "summary-eval.json"
SUMMARY = "study-summary.json"
FIGURE = "study.png"
STUDY_EVAL_SEED = 4_000_000   # and + 1, + 2: used by no training run and by no other evaluation of the project
RATE_HALF_WIDTH = 0.05        # a rate's 95% interval at its bar is at most this wide either side
REFERENCE_PAIR = (GoalConfig().x1, GoalConfig().x2)   # the search's start and the baseline's switches: (2, 5)


@dataclasses.dataclass(frozen=True)
class SummarySettings:
    # enough episodes that a rate's Wilson interval at its bar is at most +-RATE_HALF_WIDTH: an expert's falls
    # at 0 and the recovery rate at its bar; the composite's falls, goals ahead and all goals at theirs
    expert_episodes: int = max(episodes_for_half_width(0.0, RATE_HALF_WIDTH),
                               episodes_for_half_width(RECOVERY_RATE_MIN, RATE_HALF_WIDTH))
    goal_episodes: int = max(episodes_for_half_width(r, RATE_HALF_WIDTH)
                             for r in (COMPOSITE_FALLS_MAX, GOALS_AHEAD_MIN, GOALS_ALL_MIN))
    estimator_episodes: int = 20   # per gait: an RMSE over every step, not a rate (README's count)
    seed: int = STUDY_EVAL_SEED


def summary_settings(episodes: int | None = None, seed: int | None = None) -> SummarySettings:
    """The default settings, every episode count `episodes` where given."""
    counts = {} if episodes is None else {k: episodes for k in ("expert_episodes", "goal_episodes",
                                                                  "estimator_episodes")}
    return dataclasses.replace(SummarySettings(), **counts, **({} if seed is None else {"seed": seed}))


# ---------------------------------------------------------------------- one seed
def _expert_metrics(policies: Path, settings: SummarySettings) -> dict:
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import load_policy

    out = {}
    for skill in EXPERTS:
        policy = load_policy(policies / skill)
        config = evaluation_config(policy, skill)
        r = evaluate(config, policy.act, episodes=settings.expert_episodes, seed=settings.seed)
        out[f"expert/{skill}/fall_rate"] = r["fall_rate"]
        if skill == "recovery":
            out["expert/recovery/recovery_rate"] = r["recovery_success_rate"]
            continue
        out[f"expert/{skill}/contact_match"] = r["contact_match"]
        out[f"expert/{skill}/speed"] = r["mean_forward_speed"]
        if config.target_speed is not None:
            out[f"expert/{skill}/speed_error"] = r["mean_forward_speed"] - config.target_speed
    return out


def _goal_metrics(policies: Path, settings: SummarySettings) -> dict:
    """The composite's and the baseline's goal metrics on the same episodes, the goal task's 10 s."""
    from skillswitch.evaluate.multiskill import evaluate_multiskill
    from skillswitch.policies.multiskill import load_multiskill, switching_policy

    out = {}
    for key, policy in (("composite", load_multiskill(policies / "multiskill")), ("baseline", switching_policy(policies))):
        r = evaluate_multiskill(policy, episodes=settings.goal_episodes, seed=settings.seed,
                                episode_steps=GoalConfig().episode_steps)
        out.update({f"{key}/goal_reach": r["goal_reach_rate"], f"{key}/goal_reach_ahead": r["goal_reach_rate_front"],
                    f"{key}/fall_rate": r["fall_rate"]})
        for band, gait in zip(BANDS, SWITCH_PATTERNS):
            led = r["bands"][band]["dominant_fraction"]
            out[f"{key}/lead_{band}"] = None if led is None else led[gait]
        changes = r["transitions"]
        out[f"{key}/falls_after_gait_change"] = changes["falls_within_2s"] / changes["count"] if changes["count"] \
            else None
    return out


def _switch_metrics(policies: Path, settings: SummarySettings) -> dict:
    """The discovered (x1, x2) and its advantage over REFERENCE_PAIR on the composite's own objective, in
    paired standard errors (positive: better); None where the composite cannot move its switches."""
    from skillswitch.evaluate.sweep import sweep_thresholds
    from skillswitch.policies.multiskill import load_multiskill

    composite = load_multiskill(policies / "multiskill")
    found = (float(composite.metadata["x1"]), float(composite.metadata["x2"]))
    out = {"switch/x1": found[0], "switch/x2": found[1], "switch/advantage_se": None}
    if composite.observes_thresholds and found != REFERENCE_PAIR:
        sweep = sweep_thresholds(policies / "multiskill", [REFERENCE_PAIR, found], settings.goal_episodes,
                                 settings.seed + 2, reference=REFERENCE_PAIR, progress_bar=False)
        reference, cell = sweep["cells"]
        better = (cell["mean"] - reference["mean"]) * (1 if sweep["higher_is_better"] else -1)
        out["switch/advantage_se"] = better / cell["paired_se"] if cell["paired_se"] else None
    return out


def _estimator_metrics(policies: Path, settings: SummarySettings) -> dict:
    """The estimator's forward-velocity RMSE over every step of every gait's episodes."""
    from skillswitch.evaluate.estimator import evaluate_estimator
    from skillswitch.policies.estimator import load_estimator
    from skillswitch.tasks.sensors import sensor_config

    estimator = load_estimator(policies / "estimator")
    r = evaluate_estimator(estimator, policies, episodes=settings.estimator_episodes, seed=settings.seed,
                           sensors=sensor_config(estimator.metadata["data"]["sensors"]))
    gaits = r["gaits"].values()
    steps = sum(g["steps"] for g in gaits)
    return {"estimator/rmse_forward": math.sqrt(sum(g["steps"] * g["rmse"][0] ** 2 for g in gaits) / steps)}


def _wall_clock_metrics(record: dict) -> dict:
    return {**{f"wall_clock_s/{row['name']}": row["wall_clock_s"] for row in record["stages"]},
            "wall_clock_s/total": record["total_wall_clock_s"]}


def seed_evaluation(run: Path, settings: SummarySettings) -> dict:
    """The finished run's metrics, from its cache (summary-eval.json) when that was made with these settings
    of this run, else evaluated now and cached."""
    record = read_record(run)
    key = json.loads(jsonio.dumps({"settings": dataclasses.asdict(settings),
                                   "stages": {row["name"]: row["config_sha256"] for row in record["stages"]}}))
    path = run / SEED_EVALUATION
    try:
        cached = json.loads(path.read_text())
        if cached["key"] == key:
            return cached
    except (OSError, ValueError, KeyError, TypeError):
        pass   # none yet, or one cut short: evaluate again
    start = time.monotonic()
    policies = run / "policies"
    metrics = {**_expert_metrics(policies, settings), **_goal_metrics(policies, settings),
               **_switch_metrics(policies, settings), **_estimator_metrics(policies, settings),
               **_wall_clock_metrics(record)}
    evaluation = {"key": key, "metrics": metrics, "evaluated": datetime.datetime.now(datetime.timezone.utc).isoformat(
        timespec="seconds"), "evaluation_wall_s": time.monotonic() - start}
    write_text_atomic(path, jsonio.dumps(evaluation, indent=1) + "\n")
    return json.loads(jsonio.dumps(evaluation))


# ---------------------------------------------------------------------- over seeds
def aggregate(seeds: list[int], per_seed: list[dict]) -> dict:
    """The summary of seeds' metrics (`per_seed[i]`: seed i's {name: value}): each metric's statistics
    and each bar's pass or fail per seed, the seeds each fails on beside."""
    names = list(dict.fromkeys(name for metrics in per_seed for name in metrics))
    metrics = {name: summarize([m.get(name) for m in per_seed]) for name in names}
    bars = {bar.name: [bar.passes(m.get(bar.metric)) for m in per_seed] for bar in BARS}
    return {"seeds": list(seeds), "metrics": metrics, "bars": bars,
            "bars_failed_on": {name: [s for s, ok in zip(seeds, passed) if not ok] for name, passed in bars.items()},
            "bar_definitions": {bar.name: {"metric": bar.metric, "lo": bar.lo, "hi": bar.hi, "text": bar.text}
                                for bar in BARS}}


def study_summary(root: str | Path, settings: SummarySettings = SummarySettings(), progress_bar: bool = True) -> dict:
    """Every finished seed of the study in `root` evaluated (or read from its cache) and aggregated;
    writes root/study-summary.json and root/study.png.  Returns the summary."""
    from tqdm import tqdm

    root = Path(root)
    study = read_study(root)
    rliable_modules()   # without rliable, say so before minutes of evaluation, not after
    finished = [s for s in study["seeds"] if seed_row(root, s, [])["status"] == "done"]
    if not finished:
        raise SkillswitchError(f"{root}: no seed of the study has finished every stage of its pipeline yet "
                               "(run or resume the study first)")
    per_seed = [seed_evaluation(seed_run(root, s), settings)["metrics"]
                for s in tqdm(finished, desc="seeds", unit="seed", disable=not progress_bar)]
    summary = aggregate(finished, per_seed)
    summary.update(study={"dir": str(root), "seeds": study["seeds"], "recipe_sha256": study.get("recipe_sha256"),
                          "not_finished": [s for s in study["seeds"] if s not in finished]},
                   settings=dataclasses.asdict(settings))
    write_text_atomic(root / SUMMARY, jsonio.dumps(summary, indent=1) + "\n")
    summary_figure(summary, root / FIGURE)
    return json.loads(jsonio.dumps(summary))


def format_summary(summary: dict) -> str:
    """The summary as two tables: each metric over the seeds, and each bar's pass or fail per seed."""
    seeds = summary["seeds"]
    number = lambda v: "-" if v is None else f"{v:.3f}"
    lines = [f"{len(seeds)} finished seed{'s' if len(seeds) != 1 else ''}: {', '.join(map(str, seeds))}"
             + (" (one seed: each interval is [v, v])" if len(seeds) == 1 else ""),
             f"{'metric':<36} {'mean':>8} {'iqm':>8} {'ci95':>19}  per seed"]
    for name, m in summary["metrics"].items():
        ci = "-" if m["ci95"] is None else f"[{m['ci95'][0]:.3f}, {m['ci95'][1]:.3f}]"
        lines.append(f"{name:<36} {number(m['mean']):>8} {number(m['iqm']):>8} {ci:>19}  "
                     + " ".join(number(v) for v in m["per_seed"]))
    lines += ["", f"{'bar':<36} {'passes':>7}  fails on seeds"]
    for name, passed in summary["bars"].items():
        failed = summary["bars_failed_on"][name]
        lines.append(f"{name:<36} {sum(passed):>3}/{len(passed):<3}  {', '.join(map(str, failed)) or '-'}")
    return "\n".join(lines)


def summary_figure(summary: dict, png: str | Path, columns: int = 6) -> Path:
    """One panel per metric: each seed's value (a point), the mean with its 95% interval and the IQM
    (a diamond), and the bounds of the bars on it (dashed)."""
    from skillswitch.evaluate.figures import _pyplot, save_figure

    plt = _pyplot()
    metrics = summary["metrics"]
    rows = math.ceil(len(metrics) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.0 * columns, 2.3 * rows), squeeze=False)
    bounds = {}
    for bar in summary["bar_definitions"].values():
        bounds.setdefault(bar["metric"], []).extend(v for v in (bar["lo"], bar["hi"]) if v is not None)
    for ax, (name, m) in zip(axes.ravel(), metrics.items()):
        points = [(i, v) for i, v in enumerate(m["per_seed"]) if v is not None]
        if points:
            ax.scatter([0.1 * (i - len(m["per_seed"]) / 2) for i, _ in points], [v for _, v in points], s=14,
                       color="tab:blue", zorder=3)
            ax.errorbar([1.0], [m["mean"]], yerr=[[m["mean"] - m["ci95"][0]], [m["ci95"][1] - m["mean"]]],
                        fmt="o", color="k", capsize=4)
            ax.scatter([1.3], [m["iqm"]], marker="D", color="tab:orange", s=20)
        for bound in bounds.get(name, []):
            ax.axhline(bound, color="tab:red", ls="--", lw=0.8)
        ax.set_xticks([0, 1, 1.3], ["seeds", "mean", "IQM"], fontsize=7)
        ax.set_xlim(-0.8, 1.6)
        ax.set_title(name, fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(metrics):]:
        ax.axis("off")
    fig.suptitle(f"seeds {', '.join(map(str, summary['seeds']))}: per-seed values, mean with its 95% stratified-"
                 "bootstrap interval, IQM; dashed: bars", fontsize=10)
    return save_figure(fig, png)


__all__ = ["FIGURE", "SEED_EVALUATION", "SUMMARY", "SummarySettings", "aggregate", "format_summary",
           "seed_evaluation", "study_summary", "summary_figure", "summary_settings"]
