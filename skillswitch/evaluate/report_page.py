"""`skillswitch report`: the paper's evaluation as one self-contained HTML page.

From a folder of shipped policies (`policies/`: the five experts and
`multiskill/`) it writes `OUT/index.html` with every figure and video beside it
(relative links, inline CSS, nothing from the network) and `OUT/report.json`
with every number it measured:

  * each expert: the shipped `eval.json` and `robustness.json` (seed 1000000,
    as `skillswitch ship SKILL` wrote them) next to a re-evaluation now on
    the report's seed, and its shipped footfalls, learning curve and video;
  * the composite and the rule-switched baseline (`policies.multiskill.
    switching_policy`, trot / bound / gallop at 2 / 5 m) evaluated now on the
    same unseen episodes, side by side, transitions included, and their reach by goal
    bearing and distance as two polar maps; and each one's
    20 s showcase run (speed, weights, distance bands, roll and pitch, falls
    shaded, gait changes marked) with its video; the composite's weight bars,
    CMA-ES curves and learning curve;
  * with a seed study's summary (`study summary`'s study-summary.json, given or
    found in the policies' folder): its statistics over seeds, bars and figure.

The report's seed (UNSEEN_SEED, and + 1 for the goals-ahead batch) is used by
no training run, by no shipped eval.json (1000000) and by none of the
evaluations in README / docs (1000000, 2024, 7, 31337, 555, 4242).
"""
from __future__ import annotations

import dataclasses
import html
import json
import shutil
import time
from pathlib import Path

from skillswitch import jsonio
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.rollout import DT
from skillswitch.npzio import write_text_atomic
from skillswitch.tasks.goal import BANDS, EXPERTS, SWITCH_PATTERNS

UNSEEN_SEED = 3_000_000
EXPERT_MEDIA = ("footfalls.png", "learning_curve.png", "video.mp4")
BEARING_MAP = "goals_by_bearing.png"
# `skillswitch robustness --policy POLICIES --out POLICIES/deployment.json`: shown when it is there
DEPLOYMENT_JSON, DEPLOYMENT_FIGURE = "deployment.json", "deployment.png"


@dataclasses.dataclass(frozen=True)
class ReportSettings:
    episodes: int = 30              # composite and baseline: episodes per batch (two batches each)
    expert_episodes: int = 10       # each expert's re-evaluation now; 0: shipped numbers only
    seed: int = UNSEEN_SEED
    episode_s: float = 10.0         # the tasks' own episode length
    showcase_s: float = 20.0
    video_size: tuple[int, int] = (480, 360)


# a build that only checks the page is whole (the page says so): seconds, not minutes
QUICK = ReportSettings(episodes=2, expert_episodes=1, episode_s=2.0, showcase_s=2.0, video_size=(160, 120))


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _experts_section(policies: Path, out: Path, settings: ReportSettings, stage) -> dict:
    """Each shipped expert's files copied to out/experts/<skill>/, its shipped results, and its
    re-evaluation now (None with expert_episodes 0)."""
    from skillswitch.evaluate.rollout import evaluate, evaluation_config
    from skillswitch.policies.saved import load_policy

    section = {}
    for skill in EXPERTS:
        stage(f"expert {skill}")
        source = policies / skill
        policy = load_policy(source)
        media = out / "experts" / skill
        media.mkdir(parents=True, exist_ok=True)
        for name in EXPERT_MEDIA:
            if (source / name).is_file():
                shutil.copyfile(source / name, media / name)
        now = None
        if settings.expert_episodes:
            config = evaluation_config(policy, skill)
            config = dataclasses.replace(config, episode_steps=int(round(settings.episode_s / DT)))
            now = evaluate(config, policy.act, episodes=settings.expert_episodes, seed=settings.seed)
        section[skill] = {"shipped": _read_json(source / "eval.json"),
                          "robustness": _read_json(source / "robustness.json"), "now": now,
                          "media": [f"experts/{skill}/{n}" for n in EXPERT_MEDIA if (media / n).is_file()]}
    return section


def _showcase_files(policy, folder: Path, title: str, settings: ReportSettings, stage, bars: bool) -> dict:
    """The showcase run of `policy` as folder/showcase.png, video.mp4 (and weight_bars.png,
    footfalls.png with `bars`); returns its gait changes."""
    from skillswitch.evaluate.figures import footfall_diagram
    from skillswitch.evaluate.showcase import showcase_figure, showcase_run, showcase_video, weight_bars_figure

    stage(f"{title}: showcase")
    folder.mkdir(parents=True, exist_ok=True)
    run = showcase_run(policy, seconds=settings.showcase_s)
    showcase_figure(run, folder / "showcase.png", title=title)
    if bars:
        weight_bars_figure(run, folder / "weight_bars.png")
        footfall_diagram(run["foot_contact"], folder / "footfalls.png", title=f"{title} showcase: footfalls")
    stage(f"{title}: video")
    showcase_video(run, folder / "video.mp4", *settings.video_size, draft=True)
    return {"transitions": [dataclasses.asdict(t) for t in run["transitions"]],
            "falls": len(run["fall_onsets"]),
            "seconds": settings.showcase_s}


def _study_summary(policies: Path, study: Path | None, out: Path) -> dict | None:
    """The seed study's summary from `study` (a study's folder) or, without one, the policies' folder
    (None if it has none); its figure copied beside the page."""
    from skillswitch.evaluate.study_summary import FIGURE, SUMMARY

    folder = policies if study is None else Path(study)
    summary = _read_json(folder / SUMMARY)
    if summary is None and study is not None:
        raise SkillswitchError(f"{folder / SUMMARY} is missing or corrupt: run `skillswitch study summary {folder}`")
    if summary is not None and (folder / FIGURE).is_file():
        out.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(folder / FIGURE, out / FIGURE)
    return summary


def build_report(policies: str | Path, out: str | Path, settings: ReportSettings = ReportSettings(),
                 progress_bar: bool = True, study: str | Path | None = None) -> dict:
    """Write out/index.html and out/report.json (see the module; `study`: a seed study's folder);
    returns a short summary."""
    from tqdm import tqdm

    from skillswitch.evaluate.figures import bearing_map, plot_history
    from skillswitch.evaluate.multiskill import evaluate_multiskill
    from skillswitch.learn.switching import HISTORY_FILE
    from skillswitch.policies.multiskill import load_multiskill, switching_policy

    start = time.monotonic()
    policies, out = Path(policies), Path(out)
    missing = [name for name in EXPERTS if not (policies / name / "policy.json").is_file()]
    if missing or not (policies / "multiskill" / "multiskill.json").is_file():
        raise SkillswitchError(f"{policies} must hold the five experts and multiskill/ "
                               f"({', '.join(missing or ['multiskill'])} missing)")
    study_summary = _study_summary(policies, study, out)   # a bad --study is refused before anything is written
    composite = load_multiskill(policies / "multiskill")
    baseline = switching_policy(policies)
    out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=len(EXPERTS) + 7, unit="stage", disable=not progress_bar, dynamic_ncols=True)

    begun = []

    def stage(name: str) -> None:
        """The previous stage is done; `name` begins."""
        if begun:
            bar.update()
        begun.append(name)
        bar.set_description(name)

    experts = _experts_section(policies, out, settings, stage)
    episode_steps = int(round(settings.episode_s / DT))
    results = {}
    for key, policy in (("composite", composite), ("baseline", baseline)):
        stage(f"{key}: evaluation")
        results[key] = evaluate_multiskill(policy, episodes=settings.episodes, seed=settings.seed,
                                           episode_steps=episode_steps)
    showcases = {"composite": _showcase_files(composite, out / "multiskill", "composite", settings, stage, bars=True),
                 "baseline": _showcase_files(baseline, out / "baseline", "baseline", settings, stage, bars=False)}
    stage("page")
    bearing_map({key: results[key]["by_bearing"] for key in results}, out / BEARING_MAP)
    shipped = policies / "multiskill"
    if (shipped / HISTORY_FILE).is_file():
        plot_history(shipped / HISTORY_FILE, out / "multiskill" / "cma_es.png")
    if (shipped / "learning_curve.png").is_file():
        shutil.copyfile(shipped / "learning_curve.png", out / "multiskill" / "learning_curve.png")
    deployment = _read_json(policies / DEPLOYMENT_JSON)
    if deployment is not None:
        from skillswitch.evaluate.figures import robustness_figure

        robustness_figure(deployment, out / DEPLOYMENT_FIGURE)
    report = {"settings": dataclasses.asdict(settings), "quick": settings == QUICK, "policies": str(policies),
              "experts": experts, "composite": results["composite"], "baseline": results["baseline"],
              "baseline_bands": dict(zip(BANDS, baseline.bands)),
              "composite_shipped": _read_json(shipped / "eval.json"), "showcase": showcases, "deployment": deployment,
              "study": study_summary, "wall_s": time.monotonic() - start}
    write_text_atomic(out / "report.json", jsonio.dumps(report, indent=2) + "\n")
    write_text_atomic(out / "index.html", render_page(report, out))
    bar.update()
    bar.close()
    return {"out": str(out), "index": str(out / "index.html"), "wall_s": report["wall_s"],
            **{f"{k}_{m}": results[k][m] for k in results for m in ("goal_reach_rate", "goal_reach_rate_front",
                                                                  "fall_rate")},
            **{f"{k}_transitions": results[k]["transitions"]["count"] for k in results}}


# ---------------------------------------------------------------------- the page
CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; line-height: 1.45; }
h1, h2, h3 { color: #1f3b73; } table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; } th { background: #eef2f8; }
td:first-child, th:first-child { text-align: left; } .note { color: #555; font-size: 0.9em; }
img { max-width: 100%; border: 1px solid #ddd; } video { max-width: 100%; background: #000; }
.pair { display: flex; gap: 1em; flex-wrap: wrap; } .pair > div { flex: 1 1 480px; }
.expert { border-top: 2px solid #1f3b73; margin-top: 1.5em; } .warn { background: #fff3cd; padding: 0.5em; }
"""


def _number(value, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return f"{value:.{digits}f}" if isinstance(value, float) else str(value)
    return html.escape(str(value))


def _table(header: list[str], rows: list[list]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c if isinstance(c, str) else _number(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _media(path: str, alt: str) -> str:
    if path.endswith(".mp4"):
        return f'<video src="{html.escape(path)}" controls muted loop preload="metadata" title="{html.escape(alt)}"></video>'
    return f'<img src="{html.escape(path)}" alt="{html.escape(alt)}">'


def _expert_rows(name: str, e: dict) -> list[list]:
    rob = e["robustness"] or {}
    push = next((v for k, v in rob.items() if k.startswith("push_")), None)
    friction = next((v for k, v in rob.items() if k.startswith("friction_")), None)
    rows = []
    for label, r in (("shipped eval.json", e["shipped"]), ("measured now", e["now"])):
        if r is None:
            continue
        target = r.get("speed_target")
        rows.append([f"{label} (seed {r['seed']}, {r['episodes']} episodes)", _number(r["gait"]),
                     f"{_number(r['mean_forward_speed'])} / {_number(target)}", r["contact_match"],
                     r["cost_of_transport"], r["fall_rate"], r.get("recovery_success_rate"),
                     r.get("mean_recovery_time_s")])
    for label, r in (("50 N pushes (shipped)", push), ("friction 0.5 (shipped)", friction)):
        if r is not None:
            rows.append([label, _number(r["gait"]), f"{_number(r['mean_forward_speed'])} / {_number(r.get('speed_target'))}",
                         r["contact_match"], r["cost_of_transport"], r["fall_rate"], r.get("recovery_success_rate"),
                         r.get("mean_recovery_time_s")])
    return rows


def _comparison_rows(report: dict) -> list[list]:
    c, b, s = report["composite"], report["baseline"], report["composite_shipped"] or {}
    rows = [["goal reach rate (all directions)", "goal_reach_rate"], ["goal reach rate (goals within 45 deg ahead)",
                                                                      "goal_reach_rate_front"],
            ["mean time to goal, s", "mean_time_to_goal_s"], ["episodes with a fall", "fall_rate"],
            ["falls", "falls"], ["falls recovered within 3 s", "recovered_falls"]]
    out = [[label, c[key], b[key], s.get(key)] for label, key in rows]
    for band, pattern in zip(BANDS, SWITCH_PATTERNS):
        def lead(r):
            d = (r.get("bands") or {}).get(band, {}).get("dominant_fraction")
            return None if d is None else d[pattern]
        out.append([f"{band} band: {pattern} leads (fraction of steps)", lead(c), lead(b), lead(s)])
    transitions = [("gait changes", "count"), ("gait changes per episode", "per_episode"),
                   ("falls within 2 s after a change", "falls_within_2s"),
                   ("mean peak acceleration, m/s^2", "peak_acceleration_mean"),
                   ("mean peak jerk, m/s^3", "peak_jerk_mean"), ("largest peak jerk, m/s^3", "peak_jerk_max"),
                   ("mean speed drop, m/s", "speed_drop_mean"), ("mean roll excursion, deg", "roll_excursion_mean"),
                   ("mean pitch excursion, deg", "pitch_excursion_mean")]
    for label, key in transitions:
        out.append([f"transitions: {label}", c["transitions"][key], b["transitions"][key],
                    (s.get("transitions") or {}).get(key)])
    out.append(["transitions: which changes", _number(_pairs(c)), _number(_pairs(b)), "-"])
    return out


def _bearing_section(report: dict) -> list[str]:
    """The composite's and the baseline's reach by goal bearing and distance: the polar maps."""
    return ["<h3>Goals by bearing and distance</h3>",
            "<p>The same first batch cut by where its goals lie: |bearing| off the robot's initial heading in four "
            "45 deg wedges (ahead at the top, behind at the bottom; left and right together) and distance in three "
            "5 m rings. Colour and number: the fraction of the cell's episodes that reached the goal; n: its "
            "episodes.</p>", _media(BEARING_MAP, "reach by goal bearing and distance, composite and baseline")]


def _study_section(summary: dict) -> list[str]:
    """A seed study's summary: each metric over the seeds, each bar's passes, the figure."""
    from skillswitch.evaluate.study_summary import FIGURE

    seeds = summary["seeds"]
    metrics = [[name, m["mean"], m["iqm"], "-" if m["ci95"] is None else f"[{m['ci95'][0]:.3f}, {m['ci95'][1]:.3f}]",
                " ".join(_number(v, 3) for v in m["per_seed"])] for name, m in summary["metrics"].items()]
    bars = [[name, f"{sum(passed)} / {len(passed)}", ", ".join(map(str, summary["bars_failed_on"][name])) or "-"]
            for name, passed in summary["bars"].items()]
    return [f"<h2>Across training seeds ({len(seeds)}: {', '.join(map(str, seeds))})</h2>",
            "<p>From <code>skillswitch study summary</code>: every finished seed's pipeline evaluated on seeds no "
            "training used; ci95 is the mean's 95% stratified-bootstrap interval over the seeds"
            + (" (one seed: no interval)" if len(seeds) == 1 else "") + ".</p>",
            _table(["bar", "seeds passing", "fails on seeds"], bars),
            _table(["metric", "mean", "IQM", "ci95", "per seed"], metrics), _media(FIGURE, "the study's metrics")]


def _deployment_section(report: dict) -> list[str]:
    """The policies under each deployment condition (POLICIES/deployment.json), if it was measured."""
    from skillswitch.evaluate.robustness import format_robustness

    d = report.get("deployment")
    if d is None:
        return []
    return ["<h2>Deployment conditions</h2>",
            f"<p>Each condition alone at the stated magnitude, then all together, read from the policies' "
            f"<code>{DEPLOYMENT_JSON}</code> (<code>skillswitch robustness</code>, seed {d['seed']}, {d['episodes']} "
            "episodes per cell).</p>", _media(DEPLOYMENT_FIGURE, "falls and contact match per deployment condition"),
            f"<pre>{html.escape(format_robustness(d))}</pre>"]


def _pairs(r: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in r["transitions"]["pairs"].items()) or "none"


def _showcase_rows(changes: list[dict]) -> list[list]:
    return [[f"{t['source']} -> {t['target']}", t["step"] * DT, t["peak_acceleration"], t["peak_jerk"],
             t["speed_drop"], t["roll_excursion"], t["pitch_excursion"], t["fell"]] for t in changes]


def render_page(report: dict, out: Path) -> str:
    """index.html from `report` (what report.json holds); media paths relative to `out`."""
    st = report["settings"]
    c = report["composite"]
    bands = report["baseline_bands"]
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>skillswitch report</title>"
             f"<style>{CSS}</style></head><body>",
             "<h1>skillswitch: the paper's evaluation</h1>",
             "<p>A simulated Unitree A1 with five experts (recovery, trot, pace, bound, gallop) trained with SAC, "
             "composed by a gating network (the composite) whose gait switches CMA-ES placed, against the paper's "
             "rule-switched baseline.</p>"]
    if report["quick"]:
        parts.append("<p class='warn'>Quick build (<code>--quick</code>): a handful of short episodes and a short "
                     "showcase, to check that the page is whole. Its numbers mean little.</p>")
    parts.append(
        f"<p class='note'>Where the numbers come from: <b>shipped</b> numbers are read from the policies' own "
        f"<code>eval.json</code> / <code>robustness.json</code> (seed 1000000, written by <code>skillswitch ship "
        f"SKILL</code> and <code>ship multiskill</code>); <b>measured now</b> numbers come from this build, on seed "
        f"{st['seed']} (the goals-ahead batch on {st['seed'] + 1}), which no training run and no shipped evaluation "
        f"used: {st['episodes']} episodes per batch of {st['episode_s']:g} s for the composite and the baseline, "
        f"{st['expert_episodes']} per expert. Experts' footfall diagrams, learning curves and videos are the shipped "
        f"files; the showcase figures and videos are made now. This build took {report['wall_s']:.0f} s.</p>")
    # composite against baseline
    parts += ["<h2>Composite against the rule-switched baseline</h2>",
              f"<p>The same unseen goal episodes: goals d ~ U(0, 15) m in any direction, standing starts. Baseline: one "
              f"expert at a time, recovery while the trunk tilts past 60 deg, else near / mid / far = "
              f"{html.escape(bands['near'])} / {html.escape(bands['mid'])} / {html.escape(bands['far'])} at "
              f"{report['baseline']['x1']:g} / {report['baseline']['x2']:g} m. Composite switches (CMA-ES): "
              f"{c['x1']:.2f} / {c['x2']:.2f} m.</p>",
              _table(["", f"composite (now, seed {st['seed']})", f"baseline (now, seed {st['seed']})",
                      "composite (shipped eval.json)"], _comparison_rows(report)),
              "<p class='note'>Transitions: a gait change is the leading expert (argmax of the gating weights; the "
              "baseline's one-hot choice) changing from one gait to another, counted once the new leader has led "
              f"{c['transitions']['debounce_s']:.2f} s in a row (shorter flicker is ignored). In a window of "
              f"+-{c['transitions']['window_s']:.2f} s around it: peak trunk acceleration and jerk (finite differences "
              "of the trunk's linear velocity at the 25 Hz control rate), the drop in forward speed (mean before, "
              "lowest after), the roll and pitch range, and whether a fall begins within 2 s. Both columns come from "
              "one function on the first batch (see docs/design.md).</p>",
              *_bearing_section(report), *_deployment_section(report)]
    if report.get("study"):
        parts += _study_section(report["study"])
    # showcase
    show = report["showcase"]
    parts += [f"<h2>The {st['showcase_s']:g} s showcase</h2>",
              "<p>One robot, one goal that jumps further ahead every few seconds (so the run passes through the "
              "near, mid and far bands), and halfway a 350 N sideways push that knocks it over. Grey: down (from a "
              "fall until back on its feet); dotted: gait changes.</p><div class='pair'>"]
    for key, folder in (("composite", "multiskill"), ("baseline", "baseline")):
        s = show[key]
        changes, falls = len(s["transitions"]), s["falls"]
        parts += [f"<div><h3>{key}: {changes} gait change{'' if changes == 1 else 's'}, "
                  f"{falls} fall{'' if falls == 1 else 's'}</h3>",
                  _media(f"{folder}/showcase.png", f"{key} showcase"), _media(f"{folder}/video.mp4", f"{key} video"),
                  _table(["change", "at, s", "peak accel.", "peak jerk", "speed drop", "roll exc.", "pitch exc.",
                          "fall within 2 s"], _showcase_rows(s["transitions"])), "</div>"]
    parts += ["</div><h3>Composite: expert weights at a recovery, trot, bound and gallop moment of the showcase</h3>",
              _media("multiskill/weight_bars.png", "weight bars"), _media("multiskill/footfalls.png", "footfalls")]
    for name, caption in (("cma_es.png", "CMA-ES on the switch distances (shipped cma_history.json)"),
                          ("learning_curve.png", "the composite's training (shipped)")):
        if (out / "multiskill" / name).is_file():
            parts += [f"<h3>{caption}</h3>", _media(f"multiskill/{name}", caption)]
    # experts
    parts.append("<h2>The experts</h2>")
    for name, e in report["experts"].items():
        parts += [f"<div class='expert'><h3>{name}</h3>",
                  _table(["", "gait", "speed / target, m/s", "contact match", "cost of transport", "fall rate",
                          "recovered", "recovery time, s"], _expert_rows(name, e))]
        parts += [_media(p, f"{name} {Path(p).stem}") for p in e["media"]]
        parts.append("</div>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
